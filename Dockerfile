# proute HTTP service. Build: docker build -t proute .   (or tools/build-image.sh: buildah on a
# Debian base made by mmdebstrap, no registry needed)
# Run:   docker run -p 8000:8000 -v proute-data:/data proute
#
# BASE_IMAGE: pin it by digest where a registry is reachable, e.g.
#   docker build --build-arg BASE_IMAGE=python:3.11-slim@sha256:<digest> .
# (the development machines reach no image registry, so no digest could be resolved and
# written here; tools/build-image.sh passes its locally built, dated Debian base instead).
ARG BASE_IMAGE=python:3.11-slim
FROM ${BASE_IMAGE}

ARG VERSION=0.1.0
# A CA bundle for pip at build time only (behind a TLS-intercepting proxy; the build
# mounts it, tools/build-image.sh does so when the host has one). Unset: pip's default.
ARG PIP_CERT
LABEL org.opencontainers.image.title="proute" \
      org.opencontainers.image.description="p-routes: plan and track a guard's route that keeps line-of-sight with an intruder in a polygon" \
      org.opencontainers.image.version="${VERSION}" \
      org.opencontainers.image.licenses="MIT" \
      org.opencontainers.image.documentation="docs/deployment.md"

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PROUTE_STORE_URL=sqlite:////data/proute.db \
    NUMBA_CACHE_DIR=/app/.numba-cache

# The user first: this layer never changes, so code changes do not rebuild it.
RUN useradd --system --uid 10001 --home-dir /app --shell /usr/sbin/nologin proute \
    && mkdir -p /app /data /app/.numba-cache
WORKDIR /app

# Pinned, hashed dependencies (cached layer), then the build backend, pinned the same way,
# so that nothing unpinned is fetched at build time (--no-build-isolation below).
COPY requirements.lock requirements-build.lock ./
RUN python -m pip install --require-hashes --no-deps -r requirements.lock \
    && python -m pip install --require-hashes --no-deps -r requirements-build.lock
COPY pyproject.toml README.md ./
COPY proute ./proute
COPY optim ./optim
COPY service ./service
# The numba kernels (tracking step, RRT) are compiled here into NUMBA_CACHE_DIR, which the
# runtime user may write (proute/jit.py: without a writable cache they compile at start).
RUN python -m pip install --no-deps --no-build-isolation . \
    && python -m pip check \
    && python -c "from proute import rrt, tracking; rrt.warm_up(); tracking.warm_up()" \
    && chown -R proute /data /app/.numba-cache

USER proute
VOLUME ["/data"]
EXPOSE 8000

HEALTHCHECK --interval=30s --timeout=3s --start-period=20s --retries=3 \
    CMD ["python", "-c", "import sys, urllib.request; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=2).status == 200 else 1)"]

CMD ["proute", "serve", "--host", "0.0.0.0"]
