# impactsim-server image: Debian 12, multi-stage, non-root.
#   docker build -f deploy/container/Dockerfile -t impactsim .
#   docker run -p 50051:50051 impactsim
# The build stage runs the same scripts as the README and CI.
FROM debian:12 AS build
WORKDIR /src
COPY . .
RUN bash scripts/install-deps.sh && BUILD_DIR=/build bash scripts/build.sh -DIMPACTSIM_BUILD_TESTS=OFF -DIMPACTSIM_BUILD_BENCHMARKS=OFF

FROM debian:12-slim
RUN apt-get update -qq \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
      libgrpc++1.51 libprotobuf32 libyaml-cpp0.7 libsqlite3-0 libpq5 libddsc0debian libcpp-httplib0.11 libjemalloc2 ca-certificates \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --home-dir /var/lib/impactsim --create-home impactsim
COPY --from=build /build/server/impactsim-server /build/client/impactctl /usr/local/bin/
COPY --from=build /src/deploy/dds /etc/impactsim/dds
USER impactsim
WORKDIR /var/lib/impactsim
# Inside a container the server must listen on the pod/container network,
# so it does so only with a token and TLS: mount them under /run/secrets
# (docker run -v ./secrets:/run/secrets:ro); without them it refuses to
# start, naming the missing file. DDS stays on loopback unless
# CYCLONEDDS_URI points at another config.
ENV IMPACTSIM_LISTEN=0.0.0.0:50051 \
    IMPACTSIM_STORE=/var/lib/impactsim/jobs.db \
    IMPACTSIM_TOKEN_FILE=/run/secrets/token \
    IMPACTSIM_TLS_CERT=/run/secrets/tls.crt \
    IMPACTSIM_TLS_KEY=/run/secrets/tls.key
EXPOSE 50051
# The certificate names localhost; health checks need no token.
HEALTHCHECK --interval=10s --timeout=3s --start-period=5s --retries=3 \
  CMD ["impactctl", "--server", "localhost:50051", "--tls-ca", "/run/secrets/ca.crt", "--rpc-timeout", "2", "health"]
ENTRYPOINT ["impactsim-server"]
