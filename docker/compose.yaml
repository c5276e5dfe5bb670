# A rover/operator pair (docs/operator.md). On the rover's computer:
#   ROVER_IP=192.168.1.10 OPERATOR_IP=192.168.1.20 docker compose -f docker/compose.yaml up rover
# on the operator's machine (same two variables):
#   docker compose -f docker/compose.yaml up operator           # the view, ws://127.0.0.1:8765
#   docker compose -f docker/compose.yaml run --rm operator teleop   # drive from this terminal
# Discovery is scoped as `archimede up` scopes it: the stack's domain, this host only, the other
# machine as the one static peer. Host networking, so DDS sees the machine's own interfaces.
name: archimede

x-dds: &dds
  ROS_DOMAIN_ID: "42"
  ROS_AUTOMATIC_DISCOVERY_RANGE: LOCALHOST
  RMW_IMPLEMENTATION: rmw_fastrtps_cpp

services:
  rover:
    build: {context: .., dockerfile: docker/Dockerfile.ros, target: rover}
    image: archimede-rover
    network_mode: host
    ipc: host
    environment:
      <<: *dds
      ROS_STATIC_PEERS: ${OPERATOR_IP:?set OPERATOR_IP to the operator machine's address}
    devices:
      - /dev/ttyACM0:/dev/ttyACM0   # the OpenCR in USB-to-Dynamixel passthrough
    restart: unless-stopped

  operator:
    build: {context: .., dockerfile: docker/Dockerfile.ros, target: operator}
    image: archimede-operator
    network_mode: host
    ipc: host
    environment:
      <<: *dds
      ROS_STATIC_PEERS: ${ROVER_IP:?set ROVER_IP to the rover computer's address}
    stdin_open: true
    tty: true
