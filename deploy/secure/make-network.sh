#!/usr/bin/env bash
# A secured Zenoh network for a coop run: QUIC (TLS 1.3 inside) with mutual authentication
# by certificates, and an access control list, as stock Zenoh JSON5 files that
# `coop router`, `leader` and `agent` take unchanged (`--zenoh-config`). README, "Threat
# model"; RELIABILITY.md, "Security".
#
#   deploy/secure/make-network.sh OUT_DIR AGENTS HOST PORT
#
# makes, in OUT_DIR (keys readable by their owner only):
#   ca.pem, ca.key           the run's certificate authority (keep ca.key off the hosts)
#   router.pem, router.key   the router's certificate, for HOST (a DNS name or an IP)
#   node-<i>.pem, .key       node i's client certificate, common name `coop-node-<i>`
#                            (i = 0 is the leader, 1..=AGENTS the agents)
#   router.json5             `coop router --zenoh-config`: listens on quic/HOST:PORT only,
#                            requires a client certificate signed by the CA (mTLS), and
#                            lets node i put only on its own keys (below)
#   node-<i>.json5           `leader`/`agent --zenoh-config`: a client of that router
#
# The access control list (default deny) lets every node subscribe to, query and receive
# anything under `coop/**`; node i may put (state, live stats, control steps) and declare its liveliness
# token only under `coop/*/<i>/**`; every node may answer a query for the start of the run
# under way (a restarted process asks), and only the leader (node 0) may announce it (put
# on `coop/*/start`). Every node is a Zenoh *client*: all
# traffic goes through the router, which enforces the list (peers would talk directly).
#
# QUIC, not Zenoh's `tls/` transport: zenoh 1.10's TLS link reads and writes one rustls
# stream from two tasks at once (eclipse-zenoh/zenoh#2557, open), which corrupted memory
# and crashed `coop router` within seconds of a 1 kHz run here; coop is built without it.
# QUIC takes the same `transport.link.tls` settings and certificates, with separate send
# and receive streams.
set -euo pipefail
if [ $# -ne 4 ]; then
    echo "usage: $0 OUT_DIR AGENTS HOST PORT" >&2
    exit 2
fi
out=$1 agents=$2 host=$3 port=$4
case $agents in '' | *[!0-9]*) echo "$0: AGENTS must be a number, got '$agents'" >&2; exit 2 ;; esac
case $port in '' | *[!0-9]*) echo "$0: PORT must be a number, got '$port'" >&2; exit 2 ;; esac
mkdir -p "$out"
out=$(cd "$out" && pwd)
umask 077
days=30

# A key pair (EC P-256, PKCS#8) and a certificate signed by the CA.
# leaf NAME CN SAN
leaf() {
    local name=$1 cn=$2 san=$3
    openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$out/$name.key" 2>/dev/null
    openssl req -new -key "$out/$name.key" -subj "/CN=$cn" -out "$out/$name.csr"
    printf '%s\n' "basicConstraints=critical,CA:FALSE" \
        "keyUsage=critical,digitalSignature" \
        "extendedKeyUsage=serverAuth,clientAuth" \
        "subjectAltName=$san" >"$out/$name.ext"
    openssl x509 -req -in "$out/$name.csr" -CA "$out/ca.pem" -CAkey "$out/ca.key" \
        -CAcreateserial -days $days -extfile "$out/$name.ext" -out "$out/$name.pem" 2>/dev/null
    rm "$out/$name.csr" "$out/$name.ext"
}

openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$out/ca.key" 2>/dev/null
openssl req -x509 -new -key "$out/ca.key" -subj "/CN=coop run CA" -days $days \
    -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
    -out "$out/ca.pem"
if [[ $host =~ ^[0-9.]+$ || $host == *:* ]]; then san="IP:$host"; else san="DNS:$host"; fi
leaf router coop-router "$san"
for i in $(seq 0 "$agents"); do leaf "node-$i" "coop-node-$i" "DNS:coop-node-$i"; done
rm -f "$out/ca.srl"
chmod 644 "$out"/*.pem

endpoint="quic/$host:$port"
if [[ $host == *:* ]]; then endpoint="quic/[$host]:$port"; fi

# The access control list: one subject per node, by certificate common name.
rules="" subjects="" policies="" all_nodes=""
for i in $(seq 0 "$agents"); do
    rules+="
      { id: \"own-keys-$i\", flows: [\"ingress\"], permission: \"allow\",
        messages: [\"put\", \"delete\", \"liveliness_token\"], key_exprs: [\"coop/*/$i/**\"] },"
    subjects+="
      { id: \"node-$i\", cert_common_names: [\"coop-node-$i\"] },"
    policies+="
      { rules: [\"own-keys-$i\"], subjects: [\"node-$i\"] },"
    all_nodes+="\"node-$i\", "
done
cat >"$out/router.json5" <<JSON5
// coop router: QUIC with mutual authentication, and access control (deploy/secure/make-network.sh).
{
  mode: "router",
  listen: { endpoints: ["$endpoint"] },
  scouting: { multicast: { enabled: false } },
  transport: {
    link: {
      // The real-time lane (state) holds 16 express puts, as in coop's own configs
      // (runtime/src/transport/session.rs): Zenoh's 2 drop a sample at a 2 ms stall.
      tx: { queue: { size: { real_time: 16 } } },
      tls: {
        root_ca_certificate: "$out/ca.pem",
        listen_certificate: "$out/router.pem",
        listen_private_key: "$out/router.key",
        enable_mtls: true,
      },
    },
  },
  access_control: {
    enabled: true,
    default_permission: "deny",
    rules: [
      // Everyone may listen, ask and be told: the router forwards (egress) only what
      // passed its ingress rules.
      { id: "observe", flows: ["ingress", "egress"], permission: "allow",
        messages: ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query", "query"],
        key_exprs: ["coop/**"] },
      { id: "be-told", flows: ["egress"], permission: "allow",
        messages: ["put", "delete", "reply", "liveliness_token", "declare_queryable"],
        key_exprs: ["coop/**"] },
      // Every node answers a restarted process's query for the start of the run under
      // way; only the leader announces it.
      { id: "answer-start", flows: ["ingress"], permission: "allow",
        messages: ["declare_queryable", "reply"], key_exprs: ["coop/*/start"] },
      { id: "announce-start", flows: ["ingress"], permission: "allow",
        messages: ["put"], key_exprs: ["coop/*/start"] },$rules
    ],
    subjects: [$subjects
    ],
    policies: [
      { rules: ["observe", "be-told", "answer-start"], subjects: [${all_nodes%, }] },
      { rules: ["announce-start"], subjects: ["node-0"] },$policies
    ],
  },
}
JSON5

for i in $(seq 0 "$agents"); do
    cat >"$out/node-$i.json5" <<JSON5
// coop node $i (0 = the leader): a QUIC client of the coop router (deploy/secure/make-network.sh).
{
  mode: "client",
  connect: { endpoints: ["$endpoint"] },
  scouting: { multicast: { enabled: false } },
  transport: {
    link: {
      tx: { queue: { size: { real_time: 16 } } },
      tls: {
        root_ca_certificate: "$out/ca.pem",
        connect_certificate: "$out/node-$i.pem",
        connect_private_key: "$out/node-$i.key",
        enable_mtls: true,
      },
    },
  },
}
JSON5
done
chmod 644 "$out"/*.json5
echo "made a network of the leader and $agents agents in $out (router at $endpoint)"
