# One image for every zenav service; the command picks the service:
#   docker build -t zenav -f Containerfile .
#   docker run --rm zenav python -m services.planner --scenario default --connect tcp/ROUTER:7447
#
# Build arguments:
#   BASE_IMAGE  any Debian-like image with python3 (3.11+) and its venv module; default the official slim
#               image. CI uses a debootstrap-made Debian 12 (python3, python3-venv, python3-pip) imported
#               into podman, since no image registry is reachable there.
#   Offline: put wheels of the dependencies in a folder `wheelhouse/` of the build context (for example
#   `pip download -d wheelhouse --only-binary=:all: <the dependencies of pyproject.toml> setuptools wheel`);
#   pip then installs from it alone (--no-index) and the build needs no network. The wheels stay in the
#   builder stage; the final image holds only the installed virtualenv. Layers: the dependencies are
#   installed from pyproject.toml alone, so a change of the source rebuilds only the small project layer.
ARG BASE_IMAGE=docker.io/library/python:3.11-slim-bookworm

FROM ${BASE_IMAGE} AS builder
ENV PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_NO_CACHE_DIR=1
# Layer 1, cached while pyproject.toml and the wheels stay the same: the dependencies, in /opt/zenav.
# `wheelhous[e]` matches the optional wheel folder (its files land in /deps beside pyproject.toml).
COPY pyproject.toml wheelhous[e] /deps/
RUN set -e; \
    python3 -m venv /opt/zenav; \
    python3 -c 'import tomllib; p = tomllib.load(open("/deps/pyproject.toml", "rb")); print("\n".join(p["project"]["dependencies"] + p["build-system"]["requires"]))' > /deps/requirements.txt; \
    if ls /deps/*.whl >/dev/null 2>&1; then \
        echo "installing offline from wheelhouse/ ($(ls /deps/*.whl | wc -l) wheels)"; \
        echo "--no-index --find-links /deps" > /deps/pip-source; \
    else \
        echo "" > /deps/pip-source; \
    fi; \
    /opt/zenav/bin/pip install $(cat /deps/pip-source) -r /deps/requirements.txt
# Layer 2: the project itself, as a wheel (its dependencies are all in layer 1).
COPY . /src
RUN /opt/zenav/bin/pip wheel --no-deps --no-build-isolation --wheel-dir /dist /src

FROM ${BASE_IMAGE}
# A fixed uid so bind mounts (scenario or config files) have predictable ownership.
RUN useradd --system --uid 10001 --create-home --home-dir /home/zenav --shell /usr/sbin/nologin zenav
# matplotlib, headless; Python output unbuffered so `docker compose logs` is live; SIGABRT (or a crash)
# dumps every thread's Python stack, to diagnose a service that hangs.
ENV PATH=/opt/zenav/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONFAULTHANDLER=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    MPLBACKEND=Agg \
    NUMBA_CACHE_DIR=/opt/zenav/numba-cache \
    ZENOH_MODE=client \
    ZENAV_SHM=0
COPY --from=builder /opt/zenav /opt/zenav
COPY --from=builder /dist /dist
RUN /opt/zenav/bin/pip install --no-deps --no-index /dist/*.whl \
    && rm -rf /dist \
    && /opt/zenav/bin/python -c "import zenoh, pybullet, services.runtime, zenav.router; print('zenav installed')" \
    && /opt/zenav/bin/python -c "from services.behavior.modules import kernels; kernels.warm_up()" \
    && chmod -R a+rX /opt/zenav/numba-cache
# (the behavior service's compiled kernels are built once here, not at every container start)
USER zenav
WORKDIR /home/zenav
# Each service (and zenav.router, zenav.compose_goal) handles SIGTERM itself: a flag checked every 0.1 s,
# then the Zenoh session is closed. It runs as PID 1 (exec form, no shell in between), so the signal
# reaches it; compose also sets `init: true` to reap children and forward signals.
STOPSIGNAL SIGTERM
EXPOSE 7447/tcp
CMD ["zenav", "--help"]
