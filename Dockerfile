# servopath: multi-stage build, dependencies cached in their own layer, small non-root runtime.
FROM rust:1.95-slim-bookworm AS build
WORKDIR /src
# 1. Dependencies only: build against placeholder sources so this layer is reused until
#    Cargo.toml or Cargo.lock change.
COPY Cargo.toml Cargo.lock ./
RUN mkdir -p src benches bench \
 && echo 'fn main() {}' > src/main.rs \
 && touch src/lib.rs \
 && echo 'fn main() {}' > benches/core.rs \
 && echo 'fn main() {}' > bench/ceiling.rs \
 && cargo build --release --locked --bin servopath \
 && rm -rf src benches bench
# 2. The service itself, with the same command CI runs.
COPY src ./src
COPY benches ./benches
COPY bench/ceiling.rs ./bench/ceiling.rs
RUN touch src/main.rs src/lib.rs \
 && cargo build --release --locked --bin servopath \
 && cp target/release/servopath /servopath

FROM debian:bookworm-slim
RUN useradd --system --uid 10001 --no-create-home --shell /usr/sbin/nologin servopath
COPY --from=build /servopath /usr/local/bin/servopath
USER 10001
ENV SERVOPATH_BIND=0.0.0.0:8080 \
    SERVOPATH_LOG_FORMAT=json
EXPOSE 8080
# No shell tools needed: the binary asks its own /healthz.
HEALTHCHECK --interval=10s --timeout=3s --start-period=5s --retries=3 \
  CMD ["/usr/local/bin/servopath", "healthcheck"]
ENTRYPOINT ["/usr/local/bin/servopath"]
