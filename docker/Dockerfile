# A container with the stack built, for users with Docker (CI here has no Docker engine).
#   docker build -f docker/Dockerfile -t archimede .
#   docker run --rm -it archimede make demo
FROM python:3.11-slim-bookworm
RUN apt-get update && apt-get install -y --no-install-recommends \
        build-essential cmake git make procps \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /opt/archimede
COPY . .
RUN rm -rf .venv ros2_ws/build ros2_ws/install ros2_ws/log && make bootstrap
# A serial device for hardware-in-the-loop: docker run --device /dev/ttyACM0 ...
CMD ["./archimede", "--help"]
