# The SITL and the companion as two images from one file (CPU only):
#   docker build -f docker/Dockerfile --target sitl -t uav-sitl .
#   docker build -f docker/Dockerfile --target companion -t uav-companion .
# BASE_IMAGE: any Debian 12 (bookworm) image; Python 3.11 is taken from it if it has one (python:3.11-slim-bookworm,
# the default), else installed from Debian (a minbase rootfs, as scripts/container-test.sh makes with mmdebstrap).
# TORCH_INDEX_URL: where the CPU build of torch comes from (PyPI's torch is the CUDA build, gigabytes); empty: the
# pip configuration decides (a wheel folder mounted with --volume and PIP_FIND_LINKS, as on this project's CI).
ARG BASE_IMAGE=python:3.11-slim-bookworm

FROM ${BASE_IMAGE} AS base
ARG TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu
# pip settings for the build only (not kept in the image): a CA bundle, local wheel folders or indexes;
# every stage that runs pip declares them
ARG PIP_FIND_LINKS=
ARG PIP_EXTRA_INDEX_URL=
ARG PIP_CERT=
ENV DEBIAN_FRONTEND=noninteractive PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_NO_CACHE_DIR=1 JSBSIM_DEBUG=0 \
    PYTHONUNBUFFERED=1 OMP_NUM_THREADS=1 PATH=/opt/venv/bin:$PATH
RUN if ! command -v python3.11 >/dev/null; then \
      apt-get update -qq && apt-get install -y -qq --no-install-recommends python3 python3-venv ca-certificates \
      && rm -rf /var/lib/apt/lists/*; \
    fi \
    && python3.11 -m venv /opt/venv \
    && useradd --create-home --uid 1000 uav
WORKDIR /opt/uav
# the dependencies first, a layer that survives code changes: the list in pyproject.toml, read with tomllib
COPY pyproject.toml /opt/uav/
RUN if [ -n "$TORCH_INDEX_URL" ]; then pip install -q --index-url "$TORCH_INDEX_URL" torch==2.13.0; \
    else pip install -q torch==2.13.0; fi \
    && python -c "import tomllib; d = tomllib.load(open('pyproject.toml', 'rb')); print('\n'.join(d['project']['dependencies']))" \
       > /tmp/requirements.txt \
    && pip install -q -r /tmp/requirements.txt && rm /tmp/requirements.txt
ENTRYPOINT ["/opt/uav/docker/entrypoint.sh"]

# The SITL: JSBSim, the autopilot personalities, the camera rendered offscreen by Mesa (EGL, no display).
FROM base AS sitl
RUN apt-get update -qq && apt-get install -y -qq --no-install-recommends libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri \
    && rm -rf /var/lib/apt/lists/*
ARG PIP_FIND_LINKS= PIP_EXTRA_INDEX_URL= PIP_CERT=
COPY . /opt/uav
RUN pip install -q --no-deps . && chmod +x docker/entrypoint.sh
USER uav
# Zenoh (camera frames, truth) and the MAVLink link it sends to (UAV_MAVLINK_OUT)
EXPOSE 7447/tcp
HEALTHCHECK --interval=10s --timeout=8s --start-period=60s --retries=3 CMD ["/opt/uav/docker/entrypoint.sh", "health"]
CMD ["sitl"]

# The companion: perception, mission, bridge; no GL. Also the Zenoh router (CMD router).
FROM base AS companion
ARG PIP_FIND_LINKS= PIP_EXTRA_INDEX_URL= PIP_CERT=
COPY . /opt/uav
RUN pip install -q --no-deps . && chmod +x docker/entrypoint.sh
USER uav
EXPOSE 14540/udp 8765/tcp 7447/tcp
HEALTHCHECK --interval=10s --timeout=8s --start-period=60s --retries=3 CMD ["/opt/uav/docker/entrypoint.sh", "health"]
CMD ["companion"]
