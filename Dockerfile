# proute HTTP service (issue 6). Build: docker build -t proute .
# Run:   docker run -p 8000:8000 -v proute-data:/data proute
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PROUTE_STORE_URL=sqlite:////data/proute.db \
    NUMBA_CACHE_DIR=/app/.numba-cache

WORKDIR /app

# Pinned dependencies first (cached layer), then the project without re-resolving them.
COPY requirements.lock ./
# requirements.lock is the complete pinned closure (pip freeze of a fresh venv): --no-deps.
RUN python -m pip install --no-deps -r requirements.lock
COPY pyproject.toml README.md ./
COPY proute ./proute
COPY optim ./optim
COPY service ./service
# The tracking step's numba kernels are compiled here into NUMBA_CACHE_DIR, which the
# runtime user may write (proute/jit.py: without a writable cache they compile at start).
RUN python -m pip install --no-deps . \
    && useradd --system --uid 10001 --home-dir /app --shell /usr/sbin/nologin proute \
    && mkdir -p /data /app/.numba-cache \
    && python -c "from proute import rrt, tracking; rrt.warm_up(); tracking.warm_up()" \
    && chown -R proute /data /app/.numba-cache

USER proute
VOLUME ["/data"]
EXPOSE 8000

HEALTHCHECK --interval=30s --timeout=3s --start-period=20s --retries=3 \
    CMD ["python", "-c", "import sys, urllib.request; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=2).status == 200 else 1)"]

CMD ["proute", "serve", "--host", "0.0.0.0"]
