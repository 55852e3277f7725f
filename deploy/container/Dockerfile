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
      libgrpc++1.51 libprotobuf32 libyaml-cpp0.7 libsqlite3-0 libddsc0debian ca-certificates \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --home-dir /var/lib/impactsim --create-home impactsim
COPY --from=build /build/server/impactsim-server /build/client/impactctl /usr/local/bin/
COPY --from=build /src/deploy/dds /etc/impactsim/dds
USER impactsim
WORKDIR /var/lib/impactsim
# Inside a container the server must listen on the pod/container network;
# DDS stays on loopback unless CYCLONEDDS_URI points at another config.
ENV IMPACTSIM_LISTEN=0.0.0.0:50051 \
    IMPACTSIM_STORE=/var/lib/impactsim/jobs.db
EXPOSE 50051
HEALTHCHECK --interval=10s --timeout=3s --start-period=5s --retries=3 \
  CMD ["impactctl", "--server", "127.0.0.1:50051", "--rpc-timeout", "2", "health"]
ENTRYPOINT ["impactsim-server"]
