# RSP images, on Debian 12 packages only. Build from the repository's root:
#   podman build --format docker -f docker/Dockerfile --target runtime -t rsp .
#   podman build --format docker -f docker/Dockerfile --target gateway -t rsp-gateway .
# (docker build takes the same arguments; --format docker keeps the HEALTHCHECK, which the OCI
# image format has no field for.) docker/check.sh builds and runs it without a registry.
ARG BASE=debian:bookworm

# Build stage: the -dev packages from the project's own setup script, then the binaries.
FROM ${BASE} AS build
COPY scripts/setup.sh /src/scripts/setup.sh
RUN /src/scripts/setup.sh --build-only && rm -rf /var/lib/apt/lists/*
COPY . /src
RUN cmake -S /src -B /build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null \
 && cmake --build /build -j"$(nproc)" --target rsp-server rsp-player-bridge rsp-player-sim \
      rsp-watch rsp-eval rsp-health rsp-map rsp-web \
 && install -D -t /out/usr/local/bin /build/bin/rsp-server /build/bin/rsp-watch \
      /build/bin/rsp-health /build/bin/rsp-map /build/bin/rsp-eval /build/bin/rsp-web \
      /build/bin/rsp-player-bridge /build/bin/rsp-player-sim

# Runtime: the shared libraries the binaries link (found with ldd and dpkg -S; their own
# dependencies come with them), a non-root user, the configs under /etc/rsp.
FROM ${BASE} AS runtime
RUN apt-get update \
 && apt-get install -y --no-install-recommends libgrpc++1.51 libprotobuf32 libspdlog1.10 libfmt9 \
      libceres3 libzstd1 \
      openssl \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --uid 10001 --user-group --home-dir /var/lib/rsp --create-home --shell /usr/sbin/nologin rsp \
 && mkdir -p /etc/rsp-tls && chown rsp:rsp /etc/rsp-tls
COPY --from=build /out/ /
COPY configs/ /etc/rsp/
# The test CA maker (rsp-make-certs DIR [NAME...]): certificates, tokens and principals.json.
COPY scripts/make-certs.sh /usr/local/bin/rsp-make-certs
USER rsp
WORKDIR /var/lib/rsp
EXPOSE 50051
# The standard grpc.health.v1 check, on the server's own port inside the container.
# TLS and principals from /etc/rsp-tls (a mounted secret: server.pem, server.key, ca.pem for
# client certificates, principals.json); the health service needs no token.
HEALTHCHECK --interval=10s --timeout=3s --start-period=5s --retries=3 \
  CMD ["rsp-health", "--server", "127.0.0.1:50051", "--tls-ca", "/etc/rsp-tls/ca.pem", \
       "--timeout-ms", "2000"]
# Also in this image: rsp-player-bridge, rsp-player-sim, rsp-watch, rsp-eval, rsp-map, rsp-web
# (--entrypoint).
ENTRYPOINT ["rsp-server"]
CMD ["--listen", "0.0.0.0:50051", "--tls-cert", "/etc/rsp-tls/server.pem", \
     "--tls-key", "/etc/rsp-tls/server.key", "--tls-client-ca", "/etc/rsp-tls/ca.pem", \
     "--principals", "/etc/rsp-tls/principals.json"]

# The gateway: Debian's nginx with the repository's config, routing sessions to rsp-servers.
# RSP_BACKENDS (space-separated HOST:PORT) and RSP_GATEWAY_LISTEN choose the routes at start;
# a config mounted at /etc/rsp-gateway/nginx.conf is used as it is instead (Kubernetes).
FROM ${BASE} AS gateway
RUN apt-get update \
 && apt-get install -y --no-install-recommends nginx \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --uid 10002 --user-group --home-dir /var/lib/rsp-gateway --create-home \
      --shell /usr/sbin/nologin rsp-gateway \
 && mkdir -p /etc/rsp-gateway && chown rsp-gateway /etc/rsp-gateway
COPY docker/gateway/ /usr/share/rsp-gateway/
USER rsp-gateway
WORKDIR /var/lib/rsp-gateway
# RSP_GATEWAY_TLS: a folder with gateway.pem, gateway.key and ca.pem (empty: plaintext).
ENV RSP_GATEWAY_LISTEN=0.0.0.0:8443 RSP_BACKENDS="rsp-server:50051" RSP_GATEWAY_TLS=/etc/rsp-tls
EXPOSE 8443
ENTRYPOINT ["/usr/share/rsp-gateway/gateway-entrypoint.sh"]
