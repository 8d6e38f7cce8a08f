# rigless-server container image. A thin wrapper over the repository's own scripts: the
# build stage runs scripts/install-deps and the CMake release preset, exactly as CI does; the
# runtime stage installs only the libraries listed in scripts/runtime-packages.
#
#   docker build -t rigless:0.1.0 .
#   docker run --rm -p 50051:50051 -p 9090:9090 rigless:0.1.0 [more rigless-server flags]
#   docker inspect --format '{{.State.Health.Status}}' CONTAINER
#
# Every rigless-server flag also reads a RIGLESS_* environment variable (rigless-server
# --help); the flags below win over the environment, and flags given to `docker run` after
# the image name come later on the command line and win over these. See docs/deploy.md.
# tests/deploy/test_dockerfile.py checks this file statically in CI; scripts/test-container
# (a release check, run by hand) builds it with podman from a debootstrapped base, without a
# registry, and runs it behind HAProxy (docs/deploy.md, "The image, built and run"):
#   podman build --isolation=chroot --format docker -t rigless:0.1.0 .   (docker keeps HEALTHCHECK)

# ---- build stage -------------------------------------------------------------------------
FROM debian:12 AS build
WORKDIR /src
# The package list first, so that the (slow) dependency layer is reused while only the
# sources change.
COPY scripts/install-deps scripts/install-deps
RUN scripts/install-deps && rm -rf /var/lib/apt/lists/*
# The tracked sources the CMake project needs (not build*/, out/ or runs/ of a work tree).
COPY CMakeLists.txt CMakePresets.json ./
COPY cmake cmake
COPY core core
COPY cli cli
COPY proto proto
COPY wire wire
COPY server server
COPY client client
COPY tools tools
COPY tests tests
COPY bench bench
COPY fuzz fuzz
COPY training/native training/native
COPY python python
# named by cmake/RiglessInstall.cmake's install rule
COPY models/default/model.safetensors models/default/model.safetensors
RUN cmake --preset release \
 && cmake --build --preset release --target rigless-server rigless

# ---- runtime stage -----------------------------------------------------------------------
FROM debian:12-slim AS runtime
COPY scripts/runtime-packages /tmp/runtime-packages
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends $(grep -v '^#' /tmp/runtime-packages) \
 && rm -rf /var/lib/apt/lists/* /tmp/runtime-packages
RUN groupadd --system --gid 10001 rigless \
 && useradd --system --uid 10001 --gid 10001 --no-create-home --home-dir /nonexistent \
      --shell /usr/sbin/nologin rigless
COPY --from=build /src/build/release/server/rigless-server /usr/bin/rigless-server
COPY --from=build /src/build/release/tools/rigless/rigless /usr/bin/rigless
COPY models/default/model.safetensors /usr/share/rigless/models/default/model.safetensors
USER 10001:10001
# 50051: gRPC (rigless.v1.Retarget, grpc.health.v1, reflection); 9090: GET /metrics
EXPOSE 50051 9090
HEALTHCHECK --interval=10s --timeout=3s --start-period=30s --retries=3 \
  CMD ["rigless", "health", "--server", "127.0.0.1:50051"]
# SIGTERM: health turns NOT_SERVING, new calls are still accepted for --drain-delay seconds
# (default 6), then calls in flight get --grace seconds (default 30), then the server exits
# 0. Give `docker stop` more than both: docker stop -t 40.
STOPSIGNAL SIGTERM
ENTRYPOINT ["rigless-server", "--listen", "0.0.0.0:50051", "--metrics-listen", "0.0.0.0:9090", "--model", "/usr/share/rigless/models/default/model.safetensors"]
CMD []
