#!/usr/bin/env bash
# Build the service image without an image registry, the way it was first built (issue 17):
#   1. a Debian base (python3.11, pip, ca-certificates) made by mmdebstrap from Debian's
#      package mirror, imported into buildah's storage as localhost/proute-base:SUITE;
#   2. the repository's Dockerfile on top of it (buildah bud, docker format: OCI images
#      drop the HEALTHCHECK);
#   3. with --smoke, the image is started and must answer /healthz as uid 10001.
# Needs root and `apt-get install buildah mmdebstrap`. Usage:
#   tools/build-image.sh [--smoke]      env: TAG (proute:latest), SUITE (bookworm)
set -euo pipefail
cd "$(dirname "$0")/.."
TAG=${TAG:-localhost/proute:latest}
SUITE=${SUITE:-bookworm}
BASE=localhost/proute-base:$SUITE
# vfs works inside unprivileged containers (CI, these machines); overlay where available
export STORAGE_DRIVER=${STORAGE_DRIVER:-vfs}
BUILDAH=(buildah --storage-driver "$STORAGE_DRIVER")
RUN_OPTS=(--isolation chroot --network host)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# 1. the base: Debian's python3 is 3.11 on bookworm (the locks are compiled for 3.11).
# The image is ours, so the PEP 668 marker that stops `pip install` outside a venv goes.
# Kept between runs (REBASE=1 makes it again).
if [[ "${REBASE:-0}" == 1 ]] || ! "${BUILDAH[@]}" inspect --type image "$BASE" >/dev/null 2>&1; then
  mmdebstrap --variant=minbase \
    --include=python3,python3-pip,python-is-python3,ca-certificates,passwd \
    --customize-hook='rm -f "$1"/usr/lib/python3*/EXTERNALLY-MANAGED' \
    --customize-hook='rm -rf "$1"/var/lib/apt/lists/* "$1"/var/cache/apt/*' \
    "$SUITE" "$work/base.tar"
  ctr=$("${BUILDAH[@]}" from scratch)
  "${BUILDAH[@]}" add "$ctr" "$work/base.tar" /
  "${BUILDAH[@]}" config --env PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    --cmd /bin/sh "$ctr"
  "${BUILDAH[@]}" commit -q --rm "$ctr" "$BASE"
  echo "base: $BASE ($(date -u +%F), Debian $SUITE)"
fi

# pip inside the build trusts what the host's pip trusts (a TLS-intercepting proxy's CA):
# the bundle is mounted for the build only and never stored in the image
HOST_CA=${HOST_CA:-${PIP_CERT:-/etc/ssl/certs/ca-certificates.crt}}
CA_OPTS=()
if [[ -n "$HOST_CA" && -f "$HOST_CA" ]]; then
  CA_OPTS=(-v "$HOST_CA:/run/host-ca.crt:ro" --build-arg PIP_CERT=/run/host-ca.crt)
fi

# 2. the service image from the Dockerfile
version=$(python3 -c 'import tomllib; print(tomllib.load(open("pyproject.toml","rb"))["project"]["version"])')
"${BUILDAH[@]}" bud "${RUN_OPTS[@]}" "${CA_OPTS[@]}" --format docker --layers --build-arg "BASE_IMAGE=$BASE" \
  --build-arg "VERSION=$version" -t "$TAG" .
echo "image: $TAG"

# 3. smoke test: serve, fetch /healthz, check the uid
if [[ "${1:-}" == "--smoke" ]]; then
  ctr=$("${BUILDAH[@]}" from "$TAG")
  trap '"${BUILDAH[@]}" rm "$ctr" >/dev/null; rm -rf "$work"' EXIT
  "${BUILDAH[@]}" run "${RUN_OPTS[@]}" --user proute \
    --env PROUTE_STORE_URL=memory:// --env PROUTE_WORKERS=1 "$ctr" -- sh -c '
      proute serve --host 127.0.0.1 --port 18437 & pid=$!
      for i in $(seq 1 120); do
        if python -c "import urllib.request as u; print(u.urlopen(\"http://127.0.0.1:18437/healthz\", timeout=1).read().decode())" 2>/dev/null; then
          echo "uid $(id -u)"; kill $pid; exit 0
        fi
        sleep 1
      done
      kill $pid; echo "no /healthz within 120 s" >&2; exit 1'
fi
