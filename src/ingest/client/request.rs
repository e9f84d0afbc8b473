//! Opening one GET: client set-up, timeouts and the 401 rounds of Basic
//! and Digest authentication.

use super::{DisconnectReason, End, Ingest, millis};
use crate::ingest::redact::describe_reqwest_error;
use reqwest::StatusCode;
use reqwest::header::{AUTHORIZATION, WWW_AUTHENTICATE};

/// Requests per attempt: the plain one, the answer to its challenge, and
/// one more for a stale or rotated nonce.
const MAX_AUTH_ROUNDS: usize = 3;

impl Ingest {
    /// Sends the GET and returns a 2xx response, answering auth challenges.
    pub(super) async fn open(&mut self) -> Result<reqwest::Response, End> {
        let client = self.client()?;
        let headers_timeout = self.source.connect_timeout + self.source.read_idle_timeout;
        for _ in 0..MAX_AUTH_ROUNDS {
            let mut request = client.get(self.source.url.clone());
            if let Some(value) = self.auth.authorize("GET", &self.uri).map_err(|e| End::Lost(e.into()))? {
                request = request.header(AUTHORIZATION, value);
            }
            let sent = tokio::select! {
                biased;
                _ = self.shutdown.cancelled() => return Err(End::Shutdown),
                sent = tokio::time::timeout(headers_timeout, request.send()) => sent,
            };
            let response = match sent {
                Err(_) => {
                    return Err(End::Lost(DisconnectReason::ResponseTimeout { timeout_ms: millis(headers_timeout) }));
                }
                Ok(Err(e)) => return Err(End::Lost(DisconnectReason::Request(describe_reqwest_error(e)))),
                Ok(Ok(r)) => r,
            };
            let status = response.status();
            if status == StatusCode::UNAUTHORIZED {
                let challenges = response.headers().get_all(WWW_AUTHENTICATE).iter().map(|v| v.as_bytes());
                self.auth.on_unauthorized(challenges).map_err(|e| End::Lost(e.into()))?;
                continue;
            }
            if !status.is_success() {
                return Err(End::Lost(DisconnectReason::Status { code: status.as_u16() }));
            }
            return Ok(response);
        }
        Err(End::Lost(DisconnectReason::Status { code: StatusCode::UNAUTHORIZED.as_u16() }))
    }

    /// The HTTP client, built on first use.
    fn client(&mut self) -> Result<reqwest::Client, End> {
        if let Some(client) = &self.http {
            return Ok(client.clone());
        }
        let tls = &self.source.tls;
        let mut builder = reqwest::Client::builder().danger_accept_invalid_certs(!tls.verify);
        for root in &tls.extra_roots {
            builder = builder.add_root_certificate(root.clone());
        }
        let client = builder
            .no_proxy()
            .connect_timeout(self.source.connect_timeout)
            .redirect(reqwest::redirect::Policy::none())
            .http1_only()
            .http1_allow_spaces_after_header_name_in_responses(true)
            .http1_allow_obsolete_multiline_headers_in_responses(true)
            .tcp_nodelay(true)
            .user_agent(concat!("respectful/", env!("CARGO_PKG_VERSION")))
            .build()
            .map_err(|e| End::Lost(DisconnectReason::Client(describe_reqwest_error(e))))?;
        self.http = Some(client.clone());
        Ok(client)
    }
}
