# Multi-stage build of rockcut-server and the rockcut client.
#   docker build -f deploy/Dockerfile -t rockcut .
#   docker run -p 8080:8080 -v rockcut-data:/var/lib/rockcut rockcut
FROM rust:1-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked -p rockcut-server -p rockcut \
 && install -Dm755 target/release/rockcut-server /out/rockcut-server \
 && install -Dm755 target/release/rockcut /out/rockcut

FROM debian:bookworm-slim
RUN apt-get update && apt-get install -y --no-install-recommends ca-certificates tini \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --home /var/lib/rockcut --create-home rockcut
COPY --from=build /out/ /usr/local/bin/
COPY scenarios /usr/share/rockcut/scenarios
USER rockcut
# The same settings as deploy/rockcut.env; override with -e.
ENV ROCKCUT_BIND=0.0.0.0:8080 \
    ROCKCUT_DATA=/var/lib/rockcut \
    ROCKCUT_JOBS=1 \
    ROCKCUT_CHECKPOINT_INTERVAL_S=30 \
    ROCKCUT_AUTH=on
VOLUME /var/lib/rockcut
EXPOSE 8080
# GET /healthz on ROCKCUT_BIND (open without a token; the image has no curl).
HEALTHCHECK --interval=30s --timeout=5s CMD ["rockcut-server", "healthcheck"]
# tini forwards SIGTERM: the server checkpoints running jobs before it exits.
ENTRYPOINT ["tini", "--", "rockcut-server", "serve"]
