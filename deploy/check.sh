#!/usr/bin/env bash
# What of deploy/ can be checked without a container engine or a cluster (ctest: deploy_check).
#   deploy/check.sh BUILD_DIR
# 1. Every YAML file parses (python3 yaml), and the Kubernetes objects have what the fleet needs:
#    grpc liveness/readiness probes on the server's port, the Secret feeding --db and PGPASSWORD,
#    the ConfigMap mounted where the entry command reads it.
# 2. The ConfigMap's reacq-server.conf is accepted by reacq-server (--print-config).
# 3. The Containerfile's entry command runs from an install tree (cmake --install of the server
#    and reacqctl into a temporary prefix): --help, and --print-config with its CMD and with the
#    compose and Kubernetes arguments.
# 4. Every shared library the installed programs link directly comes from a package that the
#    Containerfile's run stage installs (readelf NEEDED -> dpkg -S).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
build=${1:?usage: deploy/check.sh BUILD_DIR}
build=$(cd "$build" && pwd)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail=0
ok() { echo "ok: $*"; }
bad() { echo "FAIL: $*"; fail=1; }

# 1 + 2: YAML, structure, and the ConfigMap's configuration file.
python3 - "$here" "$tmp" <<'PY' || fail=1
import sys, yaml, pathlib
here, tmp = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
docs = {}
for f in sorted(list(here.glob("*.yaml")) + list(here.glob("kubernetes/*.yaml"))):
    loaded = [d for d in yaml.safe_load_all(f.read_text()) if d is not None]
    print(f"ok: {f.relative_to(here.parent)} parses ({len(loaded)} document(s))")
    for d in loaded:
        if "kind" in d:
            docs[(d["kind"], d["metadata"]["name"])] = d
errors = []
def need(cond, what):
    print(("ok: " if cond else "FAIL: ") + what)
    if not cond: errors.append(what)
dep = docs.get(("Deployment", "reacq-server"))
need(dep is not None, "a Deployment reacq-server")
c = dep["spec"]["template"]["spec"]["containers"][0]
port = c["ports"][0]["containerPort"]
for probe in ("livenessProbe", "readinessProbe"):
    need(c.get(probe, {}).get("grpc", {}).get("port") == port, f"{probe} is grpc on port {port}")
env = {e["name"]: e for e in c["env"]}
need(env["PGPASSWORD"]["valueFrom"]["secretKeyRef"]["name"] == "reacq-db", "PGPASSWORD from the Secret")
need("$(REACQ_DB_URI)" in c["args"] and env["REACQ_DB_URI"]["valueFrom"]["secretKeyRef"]["key"] in
     docs[("Secret", "reacq-db")]["stringData"], "--db from the Secret's uri")
mounts = {m["name"]: m["mountPath"] for m in c["volumeMounts"]}
need(mounts.get("conf") == "/etc/reacq", "the ConfigMap mounted at /etc/reacq")
svc = docs.get(("Service", "reacq-server"))
need(svc is not None and svc["spec"]["selector"] == dep["spec"]["selector"]["matchLabels"],
     "a Service selecting the Deployment's pods")
need(("StatefulSet", "reacq-postgres") in docs, "a PostgreSQL StatefulSet")
cm = docs[("ConfigMap", "reacq-server-conf")]
(tmp / "configmap.conf").write_text(cm["data"]["reacq-server.conf"])
(tmp / "k8s-args").write_text("\n".join(a.replace("$(REACQ_DB_URI)",
    docs[("Secret", "reacq-db")]["stringData"]["uri"]) for a in c["args"]))
compose = yaml.safe_load((here / "compose.yaml").read_text())
need(len([s for s in compose["services"] if s.startswith("reacq")]) == 2, "compose: two servers")
(tmp / "compose-args").write_text("\n".join(compose["services"]["reacq-a"]["command"]))
sys.exit(1 if errors else 0)
PY

# 3: the entry command from an install tree.
prefix=$tmp/prefix
for dir in server client/cli; do
  cmake -DCMAKE_INSTALL_PREFIX="$prefix" -P "$build/$dir/cmake_install.cmake" >/dev/null
done
mapfile -t entry < <(python3 - "$here/Containerfile" <<'PY'
import json, sys, re
text = open(sys.argv[1]).read()
for key in ("ENTRYPOINT", "CMD"):
    m = [l for l in text.splitlines() if l.startswith(key + " ")][-1]
    print(key + "\t" + "\t".join(json.loads(m[len(key) + 1:])))
PY
)
IFS=$'\t' read -r -a entrypoint <<<"${entry[0]#ENTRYPOINT$'\t'}"
IFS=$'\t' read -r -a cmd <<<"${entry[1]#CMD$'\t'}"
# The image's paths, mapped into the install tree and this checkout.
map() {
  local a=$1
  a=${a/#\/usr\/local\/bin/$prefix/bin}
  a=${a/#\/etc\/reacq\/reacq-server.conf/$here/reacq-server.conf}
  a=${a/#\/var\/lib\/reacq/$tmp/state}
  echo "$a"
}
run=()
for a in "${entrypoint[@]}"; do run+=("$(map "$a")"); done
if "${run[@]}" --help >"$tmp/help" 2>&1 && grep -q "postgresql://" "$tmp/help"; then
  ok "entry command '${entrypoint[*]} --help' runs from the install tree"
else
  bad "entry command --help"; cat "$tmp/help"
fi
mkdir -p "$tmp/state"
cmdargs=(); for a in "${cmd[@]}"; do cmdargs+=("$(map "$a")"); done
if "${run[@]}" "${cmdargs[@]}" --print-config >"$tmp/pc" 2>&1; then
  ok "entry command + CMD (${cmd[*]}) accepted (--print-config)"
else
  bad "entry command + CMD"; cat "$tmp/pc"
fi
mapfile -t compose_args <"$tmp/compose-args"
if "${run[@]}" "${compose_args[@]}" --print-config >"$tmp/pc" 2>&1; then
  ok "entry command + compose's command accepted"
else
  bad "compose command"; cat "$tmp/pc"
fi
mapfile -t k8s_args <"$tmp/k8s-args"
if "$prefix/bin/reacq-server" --config "$tmp/configmap.conf" "${k8s_args[@]}" --print-config \
     >"$tmp/pc" 2>&1; then
  ok "the ConfigMap's reacq-server.conf and the Deployment's args accepted"
else
  bad "ConfigMap configuration"; cat "$tmp/pc"
fi
if "$prefix/bin/reacqctl" --help >/dev/null 2>&1; then
  ok "reacqctl (compose's healthcheck) runs from the install tree"
else
  bad "reacqctl --help"
fi

# 4: run-stage packages cover the programs' direct libraries.
run_pkgs=$(awk '/^FROM .*12-slim/{r=1} r' "$here/Containerfile" | tr ' \\' '\n\n' | grep -E '^(lib|ca-|zlib)' | sort -u)
declare -A owner=()
paths=()
for bin in "$prefix"/bin/*; do
  for lib in $(readelf -d "$bin" | sed -n 's/.*NEEDED.*\[\(.*\)\]/\1/p'); do
    path=$(ldconfig -p | awk -v l="$lib" '$1 == l && !f {print $NF; f = 1}')
    if [[ -z "$path" ]]; then
      bad "$(basename "$bin"): $lib not found"
      continue
    fi
    paths+=("$(readlink -f "$path")")
    owner["$(readlink -f "$path")"]="$(basename "$bin") needs $lib"
  done
done
# One dpkg -S for all of them (it is slow per call); /usr/lib/X is registered as /lib/X for the
# packages that install into /lib (merged /usr).
declare -A found=()
while IFS= read -r line; do
  pkg=${line%%:*}
  file=${line##*: }
  found["/usr${file#/usr}"]=1
  case "$pkg" in libc6|libgcc-s1|libstdc++6) continue ;; esac  # in the base image
  grep -qx "$pkg" <<<"$run_pkgs" ||
    bad "${owner["/usr${file#/usr}"]:-$file} ($pkg), not installed by the Containerfile's run stage"
done < <(for p in $(printf '%s\n' "${paths[@]}" | sort -u); do echo "$p"; echo "${p#/usr}"; done |
           xargs dpkg -S 2>/dev/null | grep -v '^diversion')
for p in $(printf '%s\n' "${paths[@]}" | sort -u); do
  [[ -n "${found["/usr${p#/usr}"]:-}" ]] || bad "${owner[$p]}: no Debian package owns $p"
done
[[ $fail -eq 0 ]] && ok "every directly linked library's package is in the run stage"

if [[ $fail -ne 0 ]]; then
  echo "deploy check: FAILED"
  exit 1
fi
echo "deploy check: passed (not checked here: building the image, running compose, a cluster)"
