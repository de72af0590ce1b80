# The agv image for sweeps on a cluster: the release binary, the shipped robot and worlds, and
# Mesa's lavapipe Vulkan driver, so the cameras render on the CPU of any node (no GPU needed).
#
#   docker build -f deploy/Dockerfile -t agv:latest .
#   docker run --rm -v $PWD/out:/out agv:latest sweep /opt/agv/deploy/sweeps/every_world.toml --out /out
#
# The source stays at /opt/agv, where it was built: the binary finds its default robot file and
# worlds there.
FROM rust:1.95-bookworm AS build
WORKDIR /opt/agv
COPY . .
RUN cargo build --release --locked --bin agv

FROM debian:bookworm-slim
RUN apt-get update \
    && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
        mesa-vulkan-drivers libvulkan1 ca-certificates \
    && rm -rf /var/lib/apt/lists/*
COPY --from=build /opt/agv/target/release/agv /usr/local/bin/agv
COPY --from=build /opt/agv/robot /opt/agv/robot
COPY --from=build /opt/agv/worlds /opt/agv/worlds
COPY --from=build /opt/agv/deploy/sweeps /opt/agv/deploy/sweeps
ENV WGPU_BACKEND=vulkan \
    XDG_RUNTIME_DIR=/tmp
WORKDIR /opt/agv
ENTRYPOINT ["agv"]
