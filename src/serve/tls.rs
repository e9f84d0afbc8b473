//! HTTPS on the viewer side: rustls (with the ring provider reqwest already
//! brings) over a PEM certificate chain and private key from the config.
//!
//! Viewer logins are HTTP Basic, whose password crosses the wire in the
//! clear; with `server.tls_cert` and `server.tls_key` set the proxy serves
//! `https://` only, so logins and masked frames are encrypted without a
//! reverse proxy in front.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use tokio_rustls::TlsAcceptor;
use tokio_rustls::rustls::ServerConfig;
use tokio_rustls::rustls::pki_types::pem::PemObject;
use tokio_rustls::rustls::pki_types::{CertificateDer, PrivateKeyDer};

/// Largest certificate or key file read, bytes.
pub const MAX_PEM_BYTES: u64 = 1 << 20;

/// Why the certificate or key could not be used. Names files, never key bytes.
#[derive(Debug, thiserror::Error)]
pub enum TlsError {
    #[error("{path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("{path}: larger than {MAX_PEM_BYTES} bytes")]
    TooLarge { path: String },
    #[error("{path}: no PEM certificate in it")]
    NoCertificate { path: String },
    #[error("{path}: not a PEM certificate chain ({reason})")]
    BadCertificate { path: String, reason: String },
    #[error("{path}: no PEM private key in it (PKCS#8, PKCS#1 or SEC1)")]
    NoKey { path: String },
    #[error("the certificate and key do not make a TLS server: {0}")]
    Config(String),
}

/// A loaded certificate and key, ready to accept connections.
#[derive(Clone)]
pub struct TlsSettings {
    cert_path: PathBuf,
    config: Arc<ServerConfig>,
}

impl std::fmt::Debug for TlsSettings {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TlsSettings").field("cert_path", &self.cert_path).finish_non_exhaustive()
    }
}

impl TlsSettings {
    /// Reads a PEM certificate chain (leaf first) and its private key.
    pub fn load(cert_path: &Path, key_path: &Path) -> Result<Self, TlsError> {
        let cert_pem = read_pem(cert_path)?;
        let name = || cert_path.display().to_string();
        let certs: Vec<CertificateDer<'static>> =
            CertificateDer::pem_slice_iter(&cert_pem)
                .collect::<Result<_, _>>()
                .map_err(|e| TlsError::BadCertificate { path: name(), reason: e.to_string() })?;
        if certs.is_empty() {
            return Err(TlsError::NoCertificate { path: name() });
        }
        let key_pem = read_pem(key_path)?;
        let key = PrivateKeyDer::from_pem_slice(&key_pem)
            .map_err(|_| TlsError::NoKey { path: key_path.display().to_string() })?;
        // ring, as reqwest uses: aws-lc-rs would need cmake to build.
        #[allow(deprecated)]
        let provider = Arc::new(tokio_rustls::rustls::crypto::ring::default_provider());
        let mut config = ServerConfig::builder_with_provider(provider)
            .with_safe_default_protocol_versions()
            .map_err(|e| TlsError::Config(e.to_string()))?
            .with_no_client_auth()
            .with_single_cert(certs, key)
            .map_err(|e| TlsError::Config(e.to_string()))?;
        config.alpn_protocols = vec![b"http/1.1".to_vec()];
        Ok(Self { cert_path: cert_path.to_path_buf(), config: Arc::new(config) })
    }

    pub fn acceptor(&self) -> TlsAcceptor {
        TlsAcceptor::from(Arc::clone(&self.config))
    }
}

/// A PEM file's bytes, at most [`MAX_PEM_BYTES`].
pub fn read_pem(path: &Path) -> Result<Vec<u8>, TlsError> {
    let name = || path.display().to_string();
    let meta = std::fs::metadata(path).map_err(|source| TlsError::Read { path: name(), source })?;
    if meta.len() > MAX_PEM_BYTES {
        return Err(TlsError::TooLarge { path: name() });
    }
    std::fs::read(path).map_err(|source| TlsError::Read { path: name(), source })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A self-signed certificate for 127.0.0.1 and localhost: (cert PEM, key PEM).
    pub(crate) fn self_signed() -> (String, String) {
        let key = rcgen::KeyPair::generate().unwrap();
        let params = rcgen::CertificateParams::new(vec!["127.0.0.1".to_string(), "localhost".to_string()]).unwrap();
        let cert = params.self_signed(&key).unwrap();
        (cert.pem(), key.serialize_pem())
    }

    #[test]
    fn loads_a_pair_and_names_the_file_that_is_wrong() {
        let dir = std::env::temp_dir().join(format!("respectful-tls-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (cert, key) = self_signed();
        let (c, k) = (dir.join("cert.pem"), dir.join("key.pem"));
        std::fs::write(&c, &cert).unwrap();
        std::fs::write(&k, &key).unwrap();
        let tls = TlsSettings::load(&c, &k).unwrap();
        assert!(!format!("{tls:?}").contains("PRIVATE"), "Debug shows no key");

        let err = TlsSettings::load(&k, &k).unwrap_err();
        assert!(matches!(err, TlsError::NoCertificate { .. }), "{err}");
        let err = TlsSettings::load(&c, &c).unwrap_err();
        assert!(matches!(err, TlsError::NoKey { .. }) && err.to_string().contains("cert.pem"), "{err}");
        let err = TlsSettings::load(&dir.join("missing.pem"), &k).unwrap_err();
        assert!(err.to_string().contains("missing.pem"), "{err}");
        // A key that does not belong to the certificate.
        let (_, other_key) = self_signed();
        let other = dir.join("other-key.pem");
        std::fs::write(&other, other_key).unwrap();
        let err = TlsSettings::load(&c, &other).unwrap_err();
        assert!(matches!(err, TlsError::Config(_)), "{err}");
    }
}
