# uqh-sitl and uqh-autopilot in two containers; the autopilot sends MAVLink to the
# host's 14550 (QGroundControl, MAVProxy) and 14540 (MAVSDK), where those tools listen
# by default.   docker compose -f docker/compose.yaml up --build
name: uqh
services:
  autopilot:
    build: {context: .., dockerfile: docker/Dockerfile}
    image: uqh:latest
    command: ["uqh-autopilot", "--sim", "udpin:0.0.0.0:4560",
              "--gcs", "udpout:host.docker.internal:14550",
              "--gcs", "udpout:host.docker.internal:14540",
              "--storage", "/data"]
    extra_hosts: ["host.docker.internal:host-gateway"]
    ports: ["14550:14550/udp", "14540:14540/udp"]
    volumes: ["uqh-data:/data"]
  sitl:
    image: uqh:latest
    depends_on: [autopilot]
    command: ["uqh-sitl", "--autopilot", "udpout:autopilot:4560", "--scenario", "paper-1",
              "--speed", "1", "--log", "/data/truth.csv"]
    volumes: ["uqh-data:/data"]
volumes:
  uqh-data: {}
