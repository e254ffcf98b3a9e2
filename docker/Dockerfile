# Beltrami: multi-stage build, small non-root runtime image.
# Build from the repository root: docker build -f docker/Dockerfile -t beltrami .

FROM rust:1.95-slim-bookworm AS build
WORKDIR /src
# Dependencies first, so that source edits do not rebuild them. Cargo reads every target
# Cargo.toml declares, so each [[bench]] gets a stub here (tests/tidy checks the list).
COPY Cargo.toml Cargo.lock ./
RUN mkdir -p src benches examples \
    && echo 'fn main() {}' > src/main.rs \
    && echo '' > src/lib.rs \
    && for bench in curvature jet_function; do echo 'fn main() {}' > "benches/$bench.rs"; done \
    && cargo build --release --locked --bin beltrami \
    && rm -rf src benches examples
COPY src ./src
COPY benches ./benches
COPY examples ./examples
# The viewer's page, modules and three.js bundle, embedded by src/service/http/routes/viewer.rs
# (no Node here).
COPY viewer/index.html viewer/viewer.css ./viewer/
COPY viewer/src ./viewer/src
COPY viewer/vendor ./viewer/vendor
RUN touch src/main.rs src/lib.rs \
    && cargo build --release --locked --bin beltrami \
    && strip target/release/beltrami

FROM debian:bookworm-slim AS runtime
RUN useradd --system --uid 10001 --no-create-home --shell /usr/sbin/nologin beltrami
COPY --from=build /src/target/release/beltrami /usr/local/bin/beltrami
USER 10001
ENV BELTRAMI_BIND=0.0.0.0:8080
EXPOSE 8080
HEALTHCHECK --interval=15s --timeout=5s --start-period=5s --retries=3 \
    CMD ["/usr/local/bin/beltrami", "health", "http://127.0.0.1:8080"]
STOPSIGNAL SIGTERM
ENTRYPOINT ["/usr/local/bin/beltrami"]
CMD ["serve"]
