#!/usr/bin/env bash
# What of deploy/ can be checked without a container engine or a cluster (ctest: deploy_check).
#   deploy/check.sh BUILD_DIR
# 1. Every YAML file parses (python3 yaml), and the Kubernetes objects have what the fleet needs:
#    3 replicas, a PodDisruptionBudget, spread over nodes, startup/readiness/liveness probes that
#    are reacqctl health over TLS, the Secrets feeding --db, PGPASSWORD, TLS and tokens, the
#    ConfigMap mounted where the entry command reads it, scrape annotations, pinned images,
#    sslmode=verify-full; compose has three servers with their secrets, PostgreSQL, the tablet.
# 2. The ConfigMap's reacq-server.conf is accepted by reacq-server (--print-config), its workers
#    are explicit, and the Deployment's memory limit covers the reacq_memory_bound_bytes of a
#    server started with it (docs/MEMORY.md); the image tag is the build's version.
# 3. The Containerfile's entry command runs from an install tree (cmake --install of the server,
#    reacqctl and reacq-tablet into a temporary prefix): --help; started for real with its CMD
#    and a development set of TLS files and tokens, it serves (health over TLS, a call with a
#    token, none without, the Deployment's probe command), and without the TLS files it refuses
#    to start; --print-config with the compose and Kubernetes arguments.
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
spec = dep["spec"]["template"]["spec"]
ports = {p["name"]: p["containerPort"] for p in c["ports"]}
port = ports["grpc"]
# Probes: grpc.health.v1 through reacqctl over TLS (kubelet's grpc probe has no TLS); the
# command is run against the started entry below (k8s-probe).
for probe in ("startupProbe", "livenessProbe", "readinessProbe"):
    cmd = c.get(probe, {}).get("exec", {}).get("command", [])
    need(len(cmd) > 2 and cmd[0].endswith("/reacqctl") and cmd[-1] == "health" and
         f"127.0.0.1:{port}" in cmd and "--tls-ca" in cmd,
         f"{probe} is reacqctl health over TLS on port {port}")
startup = c.get("startupProbe", {})
need(startup.get("periodSeconds", 10) * startup.get("failureThreshold", 3) >= 300,
     "the startupProbe allows at least 5 minutes (a database unreachable at start, a long load)")
(tmp / "k8s-probe").write_text("\n".join(c["readinessProbe"]["exec"]["command"]))
replicas = dep["spec"]["replicas"]
need(replicas >= 3, f"{replicas} replicas (at least 3)")
pdb = [d for (k, _), d in docs.items() if k == "PodDisruptionBudget"]
need(len(pdb) == 1 and pdb[0]["spec"]["selector"]["matchLabels"] == dep["spec"]["selector"]["matchLabels"]
     and 0 < pdb[0]["spec"].get("minAvailable", 0) < replicas,
     "a PodDisruptionBudget over the pods, minAvailable between 1 and replicas - 1")
spread = spec.get("topologySpreadConstraints", [])
need(any(t["topologyKey"] == "kubernetes.io/hostname" and
         t["labelSelector"]["matchLabels"] == dep["spec"]["selector"]["matchLabels"] for t in spread),
     "replicas spread over nodes (topologySpreadConstraints on kubernetes.io/hostname)")
need(dep["spec"].get("strategy", {}).get("rollingUpdate", {}).get("maxUnavailable") == 0,
     "a rolling update takes no replica down before its successor is ready (maxUnavailable 0)")
ann = dep["spec"]["template"]["metadata"].get("annotations", {})
need(ann.get("prometheus.io/scrape") == "true" and ann.get("prometheus.io/port") == str(ports.get("metrics")),
     f"scrape annotations on the metrics port {ports.get('metrics')}")
vols = {v["name"]: v for v in spec["volumes"]}
mounts0 = {m["mountPath"]: m["name"] for m in c["volumeMounts"]}
need(vols.get(mounts0.get("/etc/reacq-tls"), {}).get("secret", {}).get("secretName") == "reacq-tls",
     "the Secret reacq-tls mounted at /etc/reacq-tls (the entry's TLS files)")
need(vols.get(mounts0.get("/etc/reacq-auth"), {}).get("secret", {}).get("secretName") == "reacq-auth"
     and "tokens.txt" in docs.get(("Secret", "reacq-auth"), {}).get("stringData", {}),
     "the Secret reacq-auth (tokens.txt) mounted at /etc/reacq-auth")
from urllib.parse import urlsplit, parse_qs
q = parse_qs(urlsplit(docs[("Secret", "reacq-db")]["stringData"]["uri"]).query)
root = q.get("sslrootcert", [""])[0]
need(q.get("sslmode") == ["verify-full"] and any(root.startswith(m + "/") for m in mounts0),
     "the database URI has sslmode=verify-full, its sslrootcert in a mounted Secret")
inits = spec.get("initContainers", [])
secret_db = docs[("Secret", "reacq-db")]["stringData"]
mig = [i for i in inits if "--migrate" in i.get("args", [])]
if mig:
    menv = {e["name"]: e for e in mig[0].get("env", [])}
    owner_key = menv.get("REACQ_OWNER_URI", {}).get("valueFrom", {}).get("secretKeyRef", {}).get("key")
    owner_user = urlsplit(secret_db.get(owner_key or "", "")).username
    serving_user = urlsplit(secret_db["uri"]).username
    need(owner_user is not None and serving_user not in (None, owner_user),
         f"an init container runs --migrate as the owner ({owner_user}); the server runs as "
         f"another role ({serving_user})")
    need(mig[0]["image"] == c["image"], "the migrate init container runs the server's image")
else:
    need(False, "an init container runs reacq-server --migrate")
res = c.get("resources", {})
units = {"Ki": 2**10, "Mi": 2**20, "Gi": 2**30, "K": 10**3, "M": 10**6, "G": 10**9}
def qty(v):
    v = str(v)
    for u, m in units.items():
        if v.endswith(u): return int(float(v[:-len(u)]) * m)
    return int(v)
(tmp / "k8s-memory-limit").write_text(str(qty(res.get("limits", {}).get("memory", "0"))))
(tmp / "k8s-cpu-request").write_text(str(res.get("requests", {}).get("cpu", "0")))
# Images: pinned (a tag that is not latest, or a digest) everywhere; the server's tag is checked
# against reacq-server --version below.
images = []
for (k, n), d in docs.items():
    if k in ("Deployment", "StatefulSet"):
        images += [(f"{k} {n}", x["image"]) for x in d["spec"]["template"]["spec"]["containers"]]
for i in images:
    name = i[1].split("@")[0]
    tag = name.rsplit(":", 1)[1] if ":" in name.split("/")[-1] else ""
    need("@sha256:" in i[1] or (tag and tag != "latest" and "." in tag),
         f"{i[0]}: image {i[1]} pinned (a release tag or a digest)")
(tmp / "k8s-image").write_text(c["image"])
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
servers = [s for s in compose["services"] if s.startswith("reacq-")]
need(len(servers) == 3, "compose: three servers")
need("tablet" in compose["services"] and "postgres" in compose["services"],
     "compose: PostgreSQL and the tablet")
for s in servers:
    vols = [v.split(":")[-2] for v in compose["services"][s].get("volumes", [])]
    need("/etc/reacq-tls" in vols and "/etc/reacq-auth" in vols,
         f"compose: {s} mounts the TLS files and tokens")
    need("--auth-tokens" in compose["services"][s]["command"], f"compose: {s} requires tokens")
(tmp / "compose-args").write_text("\n".join(compose["services"]["reacq-1"]["command"]))
sys.exit(1 if errors else 0)
PY

# 3: the entry command from an install tree.
prefix=$tmp/prefix
for dir in server client/cli client/tablet; do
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
# The image's paths, mapped into the install tree, this checkout and a development set of TLS
# files and tokens (scripts/make-dev-certs.sh) laid out as the image expects them mounted. The
# listening port 50051 becomes 0 (any free port, written to --port-file): the address stays
# 0.0.0.0, which the server serves only with TLS.
certs=$tmp/certs
"$here/../scripts/make-dev-certs.sh" --out "$certs" --san DNS:reacq-server >/dev/null
mkdir -p "$tmp/tls" "$tmp/auth"
cp "$certs/server.crt" "$tmp/tls/tls.crt"; cp "$certs/server.key" "$tmp/tls/tls.key"
cp "$certs/ca.crt" "$tmp/tls/ca.crt"; cp "$certs/tokens.txt" "$tmp/auth/tokens.txt"
map() {
  local a=$1
  a=${a/#\/usr\/local\/bin/$prefix/bin}
  a=${a/#\/etc\/reacq\/reacq-server.conf/$here/reacq-server.conf}
  a=${a/#\/etc\/reacq-tls/$tmp/tls}
  a=${a/#\/etc\/reacq-auth/$tmp/auth}
  a=${a/#\/var\/lib\/reacq/$tmp/state}
  a=${a/%:50051/:0}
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
# The entry with its CMD started for real: it must serve (grpc.health.v1 SERVING over TLS, a
# call with the detect token answered, one without a token refused). This is the check that
# would have caught the entry that refused to start (0.0.0.0 without TLS, exit 2).
ctl=$prefix/bin/reacqctl
"${run[@]}" "${cmdargs[@]}" --port-file "$tmp/port" >"$tmp/entry.log" 2>&1 &
entry_pid=$!
started=$(date +%s%N)
for _ in $(seq 300); do
  [[ -s $tmp/port ]] && "$ctl" --server "127.0.0.1:$(cat "$tmp/port")" --tls-ca "$certs/ca.crt" \
    --timeout 2 health >/dev/null 2>&1 && break
  kill -0 "$entry_pid" 2>/dev/null || break
  sleep 0.1
done
if ! kill -0 "$entry_pid" 2>/dev/null; then
  rc=0; wait "$entry_pid" || rc=$?
  bad "the entry command + CMD exited with status $rc instead of serving:"; cat "$tmp/entry.log"
elif ! [[ -s $tmp/port ]] ||
     ! "$ctl" --server "127.0.0.1:$(cat "$tmp/port")" --tls-ca "$certs/ca.crt" health >/dev/null 2>&1; then
  bad "the entry command + CMD is not SERVING after 30 s:"; cat "$tmp/entry.log"
else
  addr=127.0.0.1:$(cat "$tmp/port")
  ok "the entry command + CMD serves: grpc.health.v1 SERVING over TLS on $addr after $((($(date +%s%N) - started) / 1000000)) ms"
  if "$ctl" --server "$addr" --tls-ca "$certs/ca.crt" --token-file "$certs/detect.token" info \
       >"$tmp/info" 2>&1 && grep -q "objects: 0" "$tmp/info"; then
    ok "the entry's server answers GetServerInfo with the detect token (SQLite in its state directory)"
  else
    bad "GetServerInfo on the entry's server:"; cat "$tmp/info"
  fi
  if "$ctl" --server "$addr" --tls-ca "$certs/ca.crt" info >"$tmp/info" 2>&1 ||
     ! grep -q UNAUTHENTICATED "$tmp/info"; then
    bad "GetServerInfo without a token was not refused UNAUTHENTICATED:"; cat "$tmp/info"
  else
    ok "the entry's server refuses a call without a token (UNAUTHENTICATED)"
  fi
  # The Deployment's probe command (its paths mapped) against the same server.
  mapfile -t probe <"$tmp/k8s-probe"
  probe_run=()
  for a in "${probe[@]}"; do
    a=$(map "$a")
    [[ $a == 127.0.0.1:0 ]] && a=$addr
    probe_run+=("$a")
  done
  if "${probe_run[@]}" >"$tmp/probe" 2>&1 && grep -q SERVING "$tmp/probe"; then
    ok "the Deployment's probe command (${probe[*]}) answers SERVING over TLS"
  else
    bad "the Deployment's probe command: ${probe_run[*]}:"; cat "$tmp/probe"
  fi
fi
kill "$entry_pid" 2>/dev/null || true
wait "$entry_pid" 2>/dev/null || true
# Without the TLS files mounted, the entry refuses to start and names the file.
mv "$tmp/tls" "$tmp/tls.away"
"${run[@]}" "${cmdargs[@]}" >"$tmp/entry.log" 2>&1 </dev/null & entry_pid=$!
for _ in $(seq 100); do kill -0 "$entry_pid" 2>/dev/null || break; sleep 0.1; done
if kill -0 "$entry_pid" 2>/dev/null; then
  kill "$entry_pid" || true
  wait "$entry_pid" 2>/dev/null || true
  bad "the entry without its TLS files started anyway"
else
  rc=0; wait "$entry_pid" || rc=$?
  if [[ $rc -ne 0 ]] && grep -qF -e /tls.crt -e /tls.key "$tmp/entry.log"; then
    ok "the entry without its TLS files refuses to start (status $rc) naming the file"
  else
    bad "the entry without its TLS files: status $rc:"; cat "$tmp/entry.log"
  fi
fi
mv "$tmp/tls.away" "$tmp/tls"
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
# The Deployment's resources against docs/MEMORY.md's bound: the server started with the
# ConfigMap's configuration reports reacq_memory_bound_bytes; the memory limit must cover it,
# and the workers must be explicit (0 = one per core of the node) and within the CPU request.
workers=$(sed -n 's/^ *workers *= *\([0-9]*\).*/\1/p' "$tmp/configmap.conf")
cpu=$(cat "$tmp/k8s-cpu-request")
if [[ -n $workers && $workers -gt 0 && ${cpu%m} =~ ^[0-9]+$ ]] &&
   { [[ $cpu == *m ]] && ((workers * 1000 <= ${cpu%m})) || ((workers <= cpu)); }; then
  ok "the ConfigMap sets workers = $workers explicitly, within the CPU request ($cpu)"
else
  bad "the ConfigMap's workers ('${workers:-unset}') must be set, above 0 and at most requests.cpu ($cpu)"
fi
mport=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
rm -f "$tmp/port"
"$prefix/bin/reacq-server" --config "$tmp/configmap.conf" --listen 127.0.0.1:0 --port-file "$tmp/port" \
  --db :memory: --auth-tokens "$tmp/auth/tokens.txt" --metrics-listen "127.0.0.1:$mport" \
  >"$tmp/cm.log" 2>&1 &
cm_pid=$!
bound=
for _ in $(seq 300); do
  bound=$(python3 - "$mport" 2>/dev/null <<'PY'
import sys, urllib.request
text = urllib.request.urlopen(f"http://127.0.0.1:{sys.argv[1]}/metrics", timeout=2).read().decode()
print(next(int(float(l.split()[1])) for l in text.splitlines() if l.startswith("reacq_memory_bound_bytes")))
PY
) && [[ -n $bound ]] && break
  kill -0 "$cm_pid" 2>/dev/null || break
  sleep 0.1
done
kill "$cm_pid" 2>/dev/null || true
wait "$cm_pid" 2>/dev/null || true
limit=$(cat "$tmp/k8s-memory-limit")
if [[ -z $bound ]]; then
  bad "the server with the ConfigMap's configuration reported no reacq_memory_bound_bytes:"; cat "$tmp/cm.log"
elif ((limit >= bound)); then
  ok "the memory limit ($limit B) covers the bound of the ConfigMap's limits ($bound B, docs/MEMORY.md)"
else
  bad "the memory limit ($limit B) is below the bound of the ConfigMap's limits ($bound B, docs/MEMORY.md)"
fi
version=$("$prefix/bin/reacq-server" --version | awk '{print $2}')
image=$(cat "$tmp/k8s-image")
if [[ ${image%%@*} == *":$version" ]]; then
  ok "the Deployment's image $image is this build's version ($version)"
else
  bad "the Deployment's image $image is not tagged with this build's version $version"
fi

if "$prefix/bin/reacqctl" --help >/dev/null 2>&1; then
  ok "reacqctl (compose's healthcheck) runs from the install tree"
else
  bad "reacqctl --help"
fi

# 4: run-stage packages cover the programs' direct libraries.
run_pkgs=$(awk '/^FROM .* AS runtime/{r=1} r' "$here/Containerfile" | tr ' \\' '\n\n' | grep -E '^(lib|ca-|zlib)' | sort -u)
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
