# dropperlife HTTP service (python -m service), settings from DROPPERLIFE_* environment variables.
#
#   docker build -t dropperlife .
#   docker run -d -p 8000:8000 -v dropperlife-data:/data dropperlife
#
# BASE_IMAGE may be any Debian-like image: python:3.12-slim (the default) brings its own Python;
# on a bare Debian image (no python3) Debian's python3 is installed with apt, so the same file
# builds on both. See docs/deploy.md.
# Classic builder compatible (no BuildKit-only syntax), so DOCKER_BUILDKIT=0 works too.

# Pin the base by digest for reproducible builds (BASE_IMAGE=python:3.12-slim@sha256:<digest>, the
# digest `docker buildx imagetools inspect python:3.12-slim` or the registry shows); the tag is the
# default because no digest could be checked from the machines this file is built on (no Docker Hub).
ARG BASE_IMAGE=python:3.12-slim
ARG VERSION=0.0.0
ARG REVISION=unknown

# ---------------------------------------------------------------------------------------------
# python: the base image with Python, venv and the certificate authorities for pip
# ---------------------------------------------------------------------------------------------
FROM ${BASE_IMAGE} AS python
# Build stages carry this label, so that their untagged images (the classic builder keeps one per
# stage) can be removed: docker image prune -f --filter label=dropperlife.stage=build
LABEL dropperlife.stage=build

ARG DEBIAN_FRONTEND=noninteractive
ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_DEFAULT_TIMEOUT=120 \
    PIP_CERT=/etc/ssl/certs/ca-certificates.crt

# Python with venv, and the CA tooling, where the base image lacks them.
RUN set -eux; \
    pkgs=""; \
    command -v python3 >/dev/null || pkgs="python3 python3-venv"; \
    command -v update-ca-certificates >/dev/null || pkgs="$pkgs ca-certificates"; \
    if [ -n "$pkgs" ]; then \
        apt-get update; \
        apt-get install -y --no-install-recommends $pkgs; \
        rm -rf /var/lib/apt/lists/* /var/cache/apt/*.bin; \
    fi

# Extra certificate authorities for pip (e.g. a TLS-intercepting proxy). docker/ca-certificates/
# holds only a .gitkeep in a normal build; they stay in the build stages, not in the final image.
COPY docker/ca-certificates/ /usr/local/share/ca-certificates/extra/
RUN update-ca-certificates

# ---------------------------------------------------------------------------------------------
# meta: the requirement lines of pyproject.toml, alone
# ---------------------------------------------------------------------------------------------
FROM python AS meta

COPY pyproject.toml docker/requirements.py /tmp/meta/
RUN python3 /tmp/meta/requirements.py /tmp/meta/pyproject.toml --extra dask > /tmp/requirements.txt \
 && python3 /tmp/meta/requirements.py --build /tmp/meta/pyproject.toml > /tmp/build-requirements.txt

# ---------------------------------------------------------------------------------------------
# deps: the runtime dependencies in a virtual environment, /opt/venv (the big, rarely changed part)
# ---------------------------------------------------------------------------------------------
FROM python AS deps

# Copied by content: a change elsewhere in pyproject.toml (version, tool settings) or in the
# sources leaves these files, and so the install below, as cached.
COPY --from=meta /tmp/requirements.txt /tmp/build-requirements.txt /tmp/
# The pinned versions (scripts/update-constraints.sh): the same dependencies in every build.
COPY constraints.txt /tmp/

# Runtime dependencies (without pip and setuptools afterwards); the package itself is not in this
# venv but in /opt/dropperlife/lib, found through a .pth file.
RUN set -eux; \
    python3 -m venv /opt/venv; \
    /opt/venv/bin/pip install -r /tmp/requirements.txt -c /tmp/constraints.txt; \
    /opt/venv/bin/pip uninstall -y pip setuptools; \
    site=$(/opt/venv/bin/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])'); \
    echo /opt/dropperlife/lib > "$site/dropperlife.pth"

# A separate venv with the build backend (build stage only).
RUN python3 -m venv /opt/build && /opt/build/bin/pip install -r /tmp/build-requirements.txt

# ---------------------------------------------------------------------------------------------
# build: the package (models, fatigue, service) into /opt/dropperlife/lib, without dependencies
# ---------------------------------------------------------------------------------------------
FROM deps AS build

WORKDIR /src
COPY pyproject.toml README* ./
COPY models/ models/
COPY fatigue/ fatigue/
COPY service/ service/
RUN /opt/build/bin/pip install --no-deps --no-build-isolation --target /opt/dropperlife/lib .

# ---------------------------------------------------------------------------------------------
# runtime: Python, the environment, the package, a non-root user; no compilers, no caches
# ---------------------------------------------------------------------------------------------
FROM ${BASE_IMAGE}

ARG VERSION
ARG REVISION
LABEL org.opencontainers.image.title="dropperlife" \
      org.opencontainers.image.description="Fatigue of railway catenary droppers: FE pantograph-catenary simulation, multibody droppers, rainflow and Miner, as an HTTP service" \
      org.opencontainers.image.version="${VERSION}" \
      org.opencontainers.image.revision="${REVISION}" \
      org.opencontainers.image.licenses="MIT" \
      dropperlife.stage=runtime

ARG DEBIAN_FRONTEND=noninteractive
RUN set -eux; \
    if ! command -v python3 >/dev/null; then \
        apt-get update; \
        apt-get install -y --no-install-recommends python3; \
        rm -rf /var/lib/apt/lists/* /var/cache/apt/*.bin /var/log/apt /var/log/dpkg.log; \
    fi; \
    groupadd --system --gid 10001 dropperlife; \
    useradd --system --uid 10001 --gid dropperlife --home-dir /home/dropperlife --create-home \
        --shell /usr/sbin/nologin dropperlife; \
    mkdir -p /data /tmp/numba /tmp/matplotlib; \
    chown dropperlife:0 /data; \
    chmod 2775 /data; \
    chmod 1777 /tmp/numba /tmp/matplotlib
# /data belongs to group 0 with group write: an arbitrary UID in group 0 (OpenShift's
# `--user 12345:0`) writes jobs and results as the built-in user does.

# Dependencies first (large; unchanged by a source change), then the package (small).
COPY --from=deps /opt/venv /opt/venv
COPY --from=build /opt/dropperlife/lib /opt/dropperlife/lib
COPY docker/healthcheck.py /opt/dropperlife/healthcheck.py

ENV PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    MPLBACKEND=Agg \
    MPLCONFIGDIR=/tmp/matplotlib \
    NUMBA_CACHE_DIR=/tmp/numba \
    DROPPERLIFE_DATA_DIR=/data \
    DROPPERLIFE_HOST=0.0.0.0 \
    DROPPERLIFE_PORT=8000

USER dropperlife:dropperlife
WORKDIR /home/dropperlife
VOLUME ["/data"]
EXPOSE 8000

HEALTHCHECK --interval=10s --timeout=5s --start-period=30s --retries=3 \
    CMD ["python", "/opt/dropperlife/healthcheck.py"]

# Exec form: the server is PID 1 and gets SIGTERM from `docker stop` (uvicorn shuts down
# gracefully; jobs left running are queued again at the next start).
ENTRYPOINT ["python", "-m", "service"]
