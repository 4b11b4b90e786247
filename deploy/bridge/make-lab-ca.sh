#!/usr/bin/env bash
# make-lab-ca.sh DIR NAME [NAME…]: a certificate authority for a lab, for rally-bridge's
# authenticated door, and a certificate for each machine NAME (signed by the CA, good for
# the TLS server and client sides, valid for NAME, localhost and 127.0.0.1).
#
#   DIR/ca.pem               the CA's certificate: every bridge's [authenticated] ca
#   DIR/ca.key               the CA's key: keep it off the robots, it signs new members
#   DIR/NAME.pem, NAME.key   NAME's certificate and key: its bridge's certificate and key
#
# An existing CA in DIR is reused, so the script adds machines to a lab. A test CA: for a
# lab's own network, not for the internet (the keys are not protected by a passphrase).
set -euo pipefail
if [ $# -lt 2 ]; then
    echo "usage: $0 DIR NAME [NAME…]" >&2
    exit 2
fi
dir=$1
shift
days=${RALLY_CA_DAYS:-365}
mkdir -p "$dir"
umask 077
if [ ! -f "$dir/ca.pem" ]; then
    openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -days "$days" \
        -subj "/CN=rally lab CA" \
        -addext "basicConstraints=critical,CA:TRUE" \
        -addext "keyUsage=critical,keyCertSign,cRLSign" \
        -keyout "$dir/ca.key" -out "$dir/ca.pem" 2>/dev/null
fi
for name in "$@"; do
    case $name in
        */* | "" | ca) echo "$0: $name is not a machine name" >&2; exit 2 ;;
    esac
    openssl req -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -subj "/CN=$name" \
        -keyout "$dir/$name.key" -out "$dir/$name.csr" 2>/dev/null
    openssl x509 -req -in "$dir/$name.csr" -CA "$dir/ca.pem" -CAkey "$dir/ca.key" \
        -CAcreateserial -days "$days" -out "$dir/$name.pem" 2>/dev/null \
        -extfile <(printf '%s\n' \
            "subjectAltName=DNS:$name,DNS:localhost,IP:127.0.0.1" \
            "basicConstraints=critical,CA:FALSE" \
            "keyUsage=critical,digitalSignature" \
            "extendedKeyUsage=serverAuth,clientAuth")
    rm "$dir/$name.csr"
    echo "$dir/$name.pem, $dir/$name.key"
done
chmod 644 "$dir/ca.pem" "$dir"/*.pem
