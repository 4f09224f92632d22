#!/usr/bin/env bash
# Builds the reacq-server image (deploy/Containerfile) with podman, from a Debian 12 base made
# here with mmdebstrap (no container registry is needed: the base is imported, never pulled).
#
#   scripts/build-image.sh [--tag TAG] [--from-install BUILD_DIR] [--rebase]
#     --tag TAG           the image's name (default localhost/reacq-server:dev)
#     --from-install DIR  the quick image: only the Containerfile's run stage, over the install
#                         tree of an existing build (cmake -P DIR/.../cmake_install.cmake, as the
#                         build stage does). Without it, the full two-stage build: the toolchain
#                         from scripts/install-deps.sh and a Release build inside the container.
#     --postgres          also build localhost/reacq-postgres:15 (deploy/postgres/Containerfile:
#                         Debian's PostgreSQL 15 with the official image's environment), for
#                         deploy/compose.yaml where docker.io/library/postgres cannot be pulled
#     --rebase            make the base again even if localhost/reacq-base:bookworm exists
#
# Needs podman, runc and mmdebstrap (scripts/install-deps.sh --containers installs them) and
# root (mmdebstrap, podman import). The podman options (REACQ_PODMAN_ARGS, default
# "--runtime /usr/sbin/runc --cgroup-manager=cgroupfs" when /usr/sbin/runc exists) and the
# limits (REACQ_PODMAN_ULIMITS, default nofile and nproc 16384/8192) are those that work on
# machines whose hard limits are below podman's defaults and whose cgroup layout crun refuses.
# Prints how long each step took. Exit status: 0 built; 1 a step failed; 2 usage.
set -euo pipefail
cd "$(dirname "$0")/.."

TAG=localhost/reacq-server:dev
FROM_INSTALL=
REBASE=0
POSTGRES=0
while (($#)); do
  case $1 in
    --tag) TAG=${2:?--tag needs a name}; shift 2 ;;
    --from-install) FROM_INSTALL=${2:?--from-install needs a build directory}; shift 2 ;;
    --rebase) REBASE=1; shift ;;
    --postgres) POSTGRES=1; shift ;;
    -h|--help) sed -n '2,21p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "build-image: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done

for tool in podman mmdebstrap; do
  command -v "$tool" >/dev/null ||
    { echo "build-image: $tool is missing (scripts/install-deps.sh --containers)" >&2; exit 1; }
done
default_args="--cgroup-manager=cgroupfs"
[[ -x /usr/sbin/runc ]] && default_args="--runtime /usr/sbin/runc $default_args"
read -r -a PODMAN <<<"podman ${REACQ_PODMAN_ARGS-$default_args}"
read -r -a ULIMITS <<<"${REACQ_PODMAN_ULIMITS---ulimit nofile=16384:16384 --ulimit nproc=8192:8192}"

step_start=0
step() { step_start=$(date +%s%N); echo "build-image: $*"; }
took() {
  local ms=$((($(date +%s%N) - step_start) / 1000000))
  printf 'build-image: %s took %d.%d s\n' "$1" $((ms / 1000)) $((ms % 1000 / 100))
}

tmp=$(mktemp -d "${TMPDIR:-/tmp}/reacq-image-XXXXXX")
trap 'rm -rf "$tmp"' EXIT

# 1. The base: Debian 12 minbase from Debian's own mirror (the host's apt sources), imported.
BASE=localhost/reacq-base:bookworm
if ((REBASE)) || ! "${PODMAN[@]}" image exists "$BASE"; then
  step "making the base $BASE with mmdebstrap (bookworm, minbase, with updates and security)"
  mmdebstrap --variant=minbase --quiet bookworm "$tmp/base.tar" \
    "deb http://deb.debian.org/debian bookworm main" \
    "deb http://deb.debian.org/debian bookworm-updates main" \
    "deb http://deb.debian.org/debian-security bookworm-security main"
  "${PODMAN[@]}" import --quiet "$tmp/base.tar" "$BASE" >/dev/null
  rm -f "$tmp/base.tar"
  took "the base"
else
  echo "build-image: using the base $BASE made on $("${PODMAN[@]}" image inspect -f '{{.Created}}' "$BASE")"
fi

build_args=(--build-arg "REACQ_BASE=$BASE" --build-arg "REACQ_RUN_BASE=$BASE")
if [[ -n "$FROM_INSTALL" ]]; then
  # 2a. The install tree of BUILD_DIR, given to the run stage as the build context `install`.
  build=$(cd "$FROM_INSTALL" && pwd)
  step "installing $build into a temporary /opt/reacq"
  for dir in server client/cli client/tablet; do
    [[ -f "$build/$dir/cmake_install.cmake" ]] ||
      { echo "build-image: $build/$dir/cmake_install.cmake is missing (build $build first)" >&2; exit 1; }
    cmake -DCMAKE_INSTALL_PREFIX="$tmp/root/opt/reacq" -P "$build/$dir/cmake_install.cmake" >/dev/null
  done
  for bin in reacq-server reacqctl reacq-tablet; do
    [[ -x "$tmp/root/opt/reacq/bin/$bin" ]] ||
      { echo "build-image: $bin is not in the install tree (build it in $build)" >&2; exit 1; }
  done
  build_args+=(--build-context "install=$tmp/root" --target runtime)
  took "the install tree"
  step "building $TAG: the run stage over the install tree"
else
  step "building $TAG: the full two-stage build (toolchain and a Release build inside)"
fi
# 2b. The image. --pull=never: everything comes from the local base; --network=host for apt.
# The image that had the tag before is removed once replaced (it would be left dangling).
previous=$("${PODMAN[@]}" image inspect -f '{{.Id}}' "$TAG" 2>/dev/null || true)
"${PODMAN[@]}" build --pull=never --network=host "${ULIMITS[@]}" "${build_args[@]}" \
  -f deploy/Containerfile -t "$TAG" . >"$tmp/build.log" 2>&1 ||
  { tail -40 "$tmp/build.log" >&2; echo "build-image: podman build failed" >&2; exit 1; }
took "the image"
current=$("${PODMAN[@]}" image inspect -f '{{.Id}}' "$TAG")
if [[ -n $previous && $previous != "$current" ]]; then
  "${PODMAN[@]}" rmi "$previous" >/dev/null 2>&1 || true  # still used by a container: kept
fi
echo "build-image: $TAG built ($("${PODMAN[@]}" image inspect -f '{{.Size}}' "$TAG" | awk '{printf "%.0f MB", $1 / 1e6}'))"

if ((POSTGRES)); then
  step "building localhost/reacq-postgres:15 (deploy/postgres/Containerfile)"
  "${PODMAN[@]}" build --pull=never --network=host "${ULIMITS[@]}" \
    --build-arg "REACQ_RUN_BASE=$BASE" -f deploy/postgres/Containerfile \
    -t localhost/reacq-postgres:15 . >"$tmp/build-pg.log" 2>&1 ||
    { tail -40 "$tmp/build-pg.log" >&2; echo "build-image: the PostgreSQL image failed" >&2; exit 1; }
  took "the PostgreSQL image"
fi
