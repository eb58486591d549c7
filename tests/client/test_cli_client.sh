#!/usr/bin/env bash
# forcefield client without a service, and its argument errors: every failure has an exit status
# in 1..127 and says what is wrong; no service answering is the clear sentence of docs/client.md.
set -euo pipefail
ff="$1"
work=$(mktemp -d)
trap 'chmod -R u+rwx "$work"; rm -rf "$work"' EXIT
export XDG_RUNTIME_DIR="$work/run"
mkdir -m 700 "$XDG_RUNTIME_DIR"

# expect_error <pattern> <args...>: fails with 0 < status < 128 and the pattern in the output.
expect_error() {
  local pattern="$1" status=0
  shift
  "$ff" "$@" > "$work/err.log" 2>&1 || status=$?
  if [ "$status" -eq 0 ] || [ "$status" -ge 128 ]; then
    echo "expected a failure with status 1..127, got $status: $*"
    cat "$work/err.log"
    exit 1
  fi
  grep -qF -- "$pattern" "$work/err.log" || { echo "missing '$pattern' in:"; cat "$work/err.log"; exit 1; }
}

control="ipc://$XDG_RUNTIME_DIR/forcefield/default.control"
expect_error "no forcefield service answers at $control: is \`forcefield serve\` running?" \
  client status --timeout-ms 100
expect_error "error (timeout)" client status --timeout-ms 100
# The runtime folder was created private.
[ "$(stat -c %a "$XDG_RUNTIME_DIR/forcefield")" = 700 ] || { echo "runtime folder not 0700"; exit 1; }
expect_error "no forcefield service answers at ipc://$XDG_RUNTIME_DIR/forcefield/arm2.control" \
  client stop --name arm2 --timeout-ms 100
expect_error "no forcefield service answers at ipc://$work/x.control" \
  client reset --endpoint "ipc://$work/x.control" --timeout-ms 100
expect_error "save needs the folder to write" client save
expect_error "only save takes a folder" client status "$work/vol"
expect_error "unknown action 'frobnicate'" client frobnicate
expect_error "action is required" client
expect_error "--name: service name 'a b'" client status --name "a b"
expect_error "--timeout-ms" client status --timeout-ms 0
# A runtime folder others can enter is refused, with what to do.
chmod 755 "$XDG_RUNTIME_DIR/forcefield"
expect_error "has mode 0755" client status --timeout-ms 100
chmod 700 "$XDG_RUNTIME_DIR/forcefield"
"$ff" client --help | grep -qF "save DIR" || { echo "--help does not list save DIR"; exit 1; }
"$ff" --help | grep -qF "client " || { echo "usage does not list client"; exit 1; }
echo "client CLI: ok"
