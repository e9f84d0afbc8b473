# respectful: privacy proxy for network cameras.
#
#   docker build -f docker/Dockerfile -t respectful .
#   docker run --rm -p 8080:8080 respectful                      # the demo camera
#   docker run --rm -p 8080:8080 -v $PWD/site.toml:/etc/respectful/site.toml:ro \
#       -v $PWD/models:/etc/respectful/models:ro respectful serve --config /etc/respectful/site.toml

FROM rust:1-slim-bookworm AS build
# libjpeg-turbo: the image is built with the turbojpeg feature (about twice
# as fast on JPEG decode and encode as the pure-Rust default), which builds
# libjpeg-turbo 3 from source with CMake and NASM and links it statically.
RUN apt-get update && apt-get install -y --no-install-recommends cmake nasm make \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY Cargo.toml Cargo.lock ./
COPY src src
COPY benches benches
COPY tests tests
COPY models models
COPY config config
RUN cargo build --release --locked --features turbojpeg --bin respectful && strip target/release/respectful

FROM debian:bookworm-slim
RUN apt-get update && apt-get install -y --no-install-recommends ca-certificates curl \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --system --uid 10001 --home-dir /nonexistent --shell /usr/sbin/nologin respectful
COPY --from=build /src/target/release/respectful /usr/local/bin/respectful
COPY --from=build /src/models /etc/respectful/models
USER 10001:10001
EXPOSE 8080
HEALTHCHECK --interval=10s --timeout=3s --start-period=20s --retries=3 \
    CMD curl -fsS http://127.0.0.1:8080/healthz || exit 1
ENTRYPOINT ["/usr/local/bin/respectful"]
CMD ["demo", "--listen", "0.0.0.0:8080"]
