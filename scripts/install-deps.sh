#!/usr/bin/env bash
# Installs what Reacq needs to build and run, from Debian 12 packages. Idempotent and
# non-interactive: packages already present are not touched, apt runs only when one is missing.
#   scripts/install-deps.sh            build + run dependencies (clang-14 and its runtime
#                                      libraries for the libFuzzer harnesses, scripts/fuzz.sh)
#   scripts/install-deps.sh --browser  also Chromium and Node.js for the tablet browser test
#   scripts/install-deps.sh --containers  also podman, runc, mmdebstrap, podman-compose and the
#                                      CNI name plugin: scripts/build-image.sh and the container
#                                      test (ctest label `container`)
#   scripts/install-deps.sh --site-pool  also Debian's opencv-doc sample images: the default
#                                      distractor pool of `reacq-eval --site` (about 95 MB)
set -euo pipefail

packages=(
  build-essential cmake ninja-build ccache pkg-config
  libopencv-dev libopencv-contrib-dev libeigen3-dev libspdlog-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler
  libsqlite3-dev sqlite3 libboost-dev nlohmann-json3-dev
  libssl-dev openssl
  libpqxx-dev postgresql python3-yaml
  python3-grpcio python3-grpc-tools python3-pytest python3-prometheus-client libcli11-dev
  zlib1g-dev clang-14 libclang-rt-14-dev
  liblink-grammar-dev link-grammar-dictionaries-en wordnet-base wordnet-dev
)
for arg in "$@"; do
  case "$arg" in
    --browser) packages+=(chromium nodejs npm) ;;
    --site-pool) packages+=(opencv-doc) ;;
    --containers) packages+=(podman runc mmdebstrap podman-compose
                             golang-github-containernetworking-plugin-dnsname curl) ;;
    *) echo "install-deps: unknown option $arg (--browser, --containers, --site-pool)" >&2; exit 2 ;;
  esac
done

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    # A tool already on PATH (e.g. node from another source) counts as present.
    case "$p" in
      nodejs) command -v node >/dev/null && continue ;;
      npm) command -v npm >/dev/null && continue ;;
    esac
    missing+=("$p")
  fi
done

if ((${#missing[@]} == 0)); then
  echo "install-deps: all ${#packages[@]} packages present"
  exit 0
fi

echo "install-deps: installing ${missing[*]}"
SUDO=""
if [[ $(id -u) -ne 0 ]]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
