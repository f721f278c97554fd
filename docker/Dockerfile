# uqh SITL: the simulator and the autopilot (see docker/compose.yaml).
FROM python:3.11-slim
WORKDIR /opt/uqh
COPY pyproject.toml README.md ./
COPY uqh_sitl ./uqh_sitl
COPY autopilot ./autopilot
COPY groundstation ./groundstation
RUN pip install --no-cache-dir . \
    && python -c "import uqh_sitl.model.plant"   # compile and cache the numba kernel at build time
# No EXPOSE: the autopilot listens only on 4560/udp for the simulator (inside the
# compose network) and sends to the ground stations' 14550/14540 (docs/notes/h-gcs.md)
CMD ["uqh-sitl", "--help"]
