"""What the UML guest runs: its PID 1 (INIT) and the agent that runs the host's scripts."""

AGENT = r'''
import json, os, signal, subprocess, sys, time

xch = sys.argv[1]
jobs = os.path.join(xch, "jobs")
seen = set()
# if the host side dies without a shutdown job, the guest powers itself off after this
IDLE_LIMIT_S = float(os.environ.get("TILTCAN_GUEST_IDLE_S", "900"))
last = time.monotonic()


def put(path, data):
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(data, fh)
    os.sync()
    os.rename(tmp, path)
    os.sync()


put(os.path.join(xch, "ready.json"), {"pid": os.getpid(), "uid": os.getuid()})
while True:
    # listdir only: hostfs would cache a negative lookup of a file not yet written
    names = sorted(n for n in os.listdir(jobs) if n.endswith(".job.json") and n not in seen)
    for n in names:
        seen.add(n)
        with open(os.path.join(jobs, n)) as fh:
            spec = json.load(fh)
        if spec.get("shutdown"):
            os.sync()
            if spec.get("poweroff"):
                os.execv(spec["poweroff"][0], spec["poweroff"])
            sys.exit(0)
        env = dict(os.environ, **spec["env"])
        t0 = time.monotonic()
        with open(os.path.join(spec["dir"], "stdout"), "w") as out, \
             open(os.path.join(spec["dir"], "stderr"), "w") as err:
            proc = subprocess.Popen(["bash", os.path.join(spec["dir"], "script.sh")],
                                    cwd=spec["dir"], env=env, stdout=out, stderr=err,
                                    stdin=subprocess.DEVNULL, start_new_session=True)
            timed_out = False
            try:
                rc = proc.wait(spec["timeout"])
            except subprocess.TimeoutExpired:
                timed_out = True
                os.killpg(proc.pid, signal.SIGKILL)
                rc = proc.wait()
        try:  # stragglers the script left behind (background candump, ...)
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        put(os.path.join(jobs, n[: -len(".job.json")] + ".done.json"),
            {"rc": rc, "timed_out": timed_out, "elapsed": time.monotonic() - t0})
        last = time.monotonic()
    if time.monotonic() - last > IDLE_LIMIT_S:
        sys.stderr.write("agent: no job for %.0f s, shutting down\n" % IDLE_LIMIT_S)
        if os.path.exists("/run/systemd/system"):
            os.execv("/bin/systemctl", ["/bin/systemctl", "poweroff", "-ff"])
        sys.exit(3)
    time.sleep(0.05)
'''

# PID 1 of the guest: a throwaway overlay root, CAN modules, then the agent or systemd.
INIT = r'''#!/bin/sh
export PATH=/usr/sbin:/usr/bin:/sbin:/bin
XCH=@XCH@
KIND=@KIND@
mount -t proc proc /proc
mount -t sysfs sysfs /sys
mount -t tmpfs -o mode=755 tmpfs /run
mkdir -p /run/m/lib /run/ov/upper /run/ov/work /run/ov/root
ln -s @MODULES@ /run/m/lib/modules
for m in overlay vcan can-raw can-bcm can-j1939; do modprobe --dirname=/run/m "$m" || echo "init: modprobe $m failed" >&2; done
R=/run/ov/root
mount -t overlay overlay -o lowerdir=/,upperdir=/run/ov/upper,workdir=/run/ov/work "$R"
mount -t proc proc "$R/proc"
mount -t sysfs sysfs "$R/sys"
mount -t devtmpfs devtmpfs "$R/dev"
mkdir -p "$R/dev/pts" "$R/dev/shm"
mount -t devpts devpts "$R/dev/pts"
mount -t tmpfs tmpfs "$R/dev/shm"
mount -t tmpfs tmpfs "$R/tmp"
mount -t tmpfs -o mode=755 tmpfs "$R/run"
# the one read-write window onto this machine: the exchange folder
mount -t hostfs -o "$XCH" none "$R$XCH"
mkdir -p "$R/lib/modules"
mount --bind @MODULES@ "$R/lib/modules"
for b in @BINDS@; do src=${b%%=*}; dst=${b#*=}; mkdir -p "$R$dst"; mount --bind "$src" "$R$dst"; done
echo "init: overlay root ready ($KIND)" >&2
if [ "$KIND" = systemd ]; then
  U="$R/etc/systemd/system"
  mkdir -p "$U"
  # tmpfiles would empty /tmp: the overlay protects this machine, masking is the second guard
  for u in systemd-tmpfiles-setup.service systemd-tmpfiles-clean.timer systemd-tmpfiles-clean.service \
           getty.target console-getty.service systemd-logind.service systemd-networkd.service \
           systemd-resolved.service systemd-timesyncd.service cron.service apt-daily.timer \
           apt-daily-upgrade.timer e2scrub_all.timer fstrim.timer; do
    ln -sf /dev/null "$U/$u"
  done
  cat > "$U/tiltcan-test-agent.service" <<EOF
[Unit]
Description=tiltcan test agent (runs the host's scenario scripts)
After=basic.target systemd-journald.service
[Service]
Type=simple
Environment=PATH=/usr/sbin:/usr/bin:/sbin:/bin HOME=/root
ExecStart=@PY@ $XCH/agent.py $XCH
StandardOutput=journal+console
StandardError=journal+console
EOF
  cat > "$U/tiltcan-test.target" <<EOF
[Unit]
Description=tiltcan test guest
Requires=basic.target
Wants=tiltcan-test-agent.service
After=basic.target
AllowIsolate=yes
EOF
  exec chroot "$R" /lib/systemd/systemd systemd.unit=tiltcan-test.target
fi
chroot "$R" /bin/sh -c "ip link add dev vcan0 type vcan; ip link set up vcan0; exec @PY@ $XCH/agent.py $XCH"
echo "init: agent exited ($?)" >&2
sync
echo o > /proc/sysrq-trigger
sleep 10
'''
