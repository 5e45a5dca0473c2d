# A container for the SITL and the companion (CPU only). Build from the repository root:
#   docker build -f docker/Dockerfile -t uav-active-perception .
#   docker run --rm -it --network host uav-active-perception bash scripts/demo.sh
# The image runs the same bootstrap as a fresh Debian 12 machine, so what is tested is what ships.
FROM python:3.11-slim-bookworm
ENV DEBIAN_FRONTEND=noninteractive PIP_DISABLE_PIP_VERSION_CHECK=1 JSBSIM_DEBUG=0
WORKDIR /opt/uav
COPY . /opt/uav
RUN bash scripts/bootstrap.sh && rm -rf /root/.cache/pip
# PX4 SITL's ports: 14540 (API / companion link) and 14550 (ground station).
EXPOSE 14540/udp 14550/udp
CMD ["bash", "scripts/demo.sh"]
