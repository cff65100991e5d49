"""Bash building blocks for scenario scripts (prepended to every daemon scenario)."""

COMMON = r"""
# Record the bus but the flood IDs 0x7A0/0x7A1, appending (candump exits when its link goes
# down). In the guest into its tmpfs: a hostfs write stalls the whole (single-threaded) UML
# kernel, and with it the daemon's output; rec_stop copies the recording to $JOB.
if [ "$GUEST" = uml ]; then RECDIR="/tmp/$(basename "$JOB")"; mkdir -p "$RECDIR"; else RECDIR="$JOB"; fi
# The recorder at SCHED_FIFO 5 (below the daemon's 10, above the sensors' canplayer) with
# an 8 MB receive buffer: at normal priority with the default 208 KB it lost 1,215-1,498
# of 12,000 replayed frames per 8 s run (by their counters) while the host stalled the
# guest, and none like this (tests/vcan/test_live_load.py needs the bus as it was).
REC_PRIO=$(chrt -f 5 true 2>/dev/null && echo "chrt -f 5" || true)
REC_BUF="-r 8388608"
rec() { $REC_PRIO candump $REC_BUF -L "$CAN,7A0~7FE" >> "$RECDIR/rec.log" 2>> "$JOB/candump.err" & REC=$!; wait_socket $REC; }
rec_stop() {
  kill $REC 2>/dev/null || true; wait $REC 2>/dev/null || true
  [ "$RECDIR" = "$JOB" ] || cp "$RECDIR/rec.log" "$JOB/rec.log"
}
now() { date +%s.%N; }
mark() { echo "$1 $(now)" >> "$JOB/events.txt"; }  # a few lines: fine on hostfs
# a process holds a socket (candump/the daemon is listening)
wait_socket() {
  for _ in $(seq 600); do ls -l "/proc/$1/fd" 2>/dev/null | grep -q socket && return 0; sleep 0.05; done
  echo "no socket in pid $1" >&2; return 1
}
# wait for N frames of one ID (hex, no 0x), at most S seconds
frames_of() { timeout "$3" candump -n "$2" "$CAN,$1:7FF" > /dev/null; }
# DAEMON_PRIO: a command prefix setting the daemon's priority, e.g. "chrt -f 10" (as
# systemd/tiltcan@.service starts it: CPUSchedulingPolicy=fifo, priority 10); none by default
start_daemon() {
  ${DAEMON_PRIO:-} "$VBIN/tiltcan" run --interface socketcan --channel "$CAN" "$@" \
      > "$RECDIR/run.out" 2> "$RECDIR/run.err" &
  DAEMON=$!
  # start-up in the guest is slow (Python imports through slow system calls)
  frames_of 200 1 240 || { echo "daemon sent no TiltEstimate" >&2; cat "$JOB/run.err" >&2; return 1; }
  mark started
}
alive() { kill -0 "$DAEMON" 2>/dev/null; }
sigterm_daemon() {
  local t0 t1 rc
  t0=$(now); kill -TERM "$DAEMON"; set +e; wait "$DAEMON"; rc=$?; set -e; t1=$(now)
  awk -v rc="$rc" -v a="$t0" -v b="$t1" 'BEGIN { printf "{\"rc\": %d, \"seconds\": %.6f}\n", rc, b - a }' \
      > "$JOB/sigterm.json"
  [ "$RECDIR" = "$JOB" ] || cp "$RECDIR/run.out" "$RECDIR/run.err" "$JOB/"
}
decode() { "$VBIN/python" -m cantools decode --single-line "$REPO/dbc/tiltcan.dbc" < "$JOB/rec.log" > "$JOB/decoded.txt"; }
"""


# tiltcan@.service installed as docs/deploy.md says, and the vcan interface brought up with
# udev told of it (the unit binds to the device); the config is each test's own
UNIT_AND_VCAN = """
        install -m 644 "$REPO/systemd/tiltcan@.service" /etc/systemd/system/
        mkdir -p /etc/systemd/system/tiltcan@.service.d
        # UML guest only: user namespaces fail here (217/USER)
        printf '[Service]\\nPrivateUsers=no\\n' > /etc/systemd/system/tiltcan@.service.d/uml-guest.conf
        systemctl daemon-reload
        ip link add dev "$CAN" type vcan
        ip link set up "$CAN"
        systemctl start systemd-udevd
        udevadm trigger --action=add --subsystem-match=net
        udevadm settle --timeout=30
"""
