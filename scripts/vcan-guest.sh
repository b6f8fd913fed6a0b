#!/bin/sh
# Inside the VM (or on a host with SocketCAN): the simulator and the daemon over
# socketcan on vcan0 in lockstep, candump beside them, then the check.
#   scripts/vcan-guest.sh OUT_DIR PROJECT_DIR
set -u
out="$1"; root="$2"; py="$root/.venv/bin/python"
step() { echo "vcan-test: $*"; }
if [ ! -e /sys/class/net/vcan0 ]; then
  modprobe vcan && ip link add dev vcan0 type vcan || { echo "vcan-test: cannot create vcan0" > "$out/result"; exit 1; }
fi
ip link set up vcan0
cd "$out"
cat > vcan.toml <<TOML
[can]
interface = "socketcan"
channel = "vcan0"
[trajectory]
duration_s = 25.0
[daemon]
startup_timeout_s = 300.0
arming_timeout_s = 120.0
lockstep_timeout_s = 60.0
[logging]
folder = "$out"
TOML
candump -L vcan0 > candump.log &
candump_pid=$!
step "daemon starting (lockstep, 3 s of simulated time)"
"$py" -m omr_rt.cli.main run --config vcan.toml --lockstep --duration 3 --json --log "$out/run.mcap" \
  > run.json 2> run.err &
daemon_pid=$!
# the simulator joins after the daemon is on the bus, so the daemon sees every frame it sends
i=0
while [ ! -s run.mcap ] && [ $i -lt 600 ]; do sleep 0.5; i=$((i + 1)); done
sleep 2
step "simulator starting"
"$py" -m firmware_sim --config vcan.toml --lockstep --json > sim.json 2> sim.err &
sim_pid=$!
wait $daemon_pid
echo $? > daemon.exit
step "daemon exited with $(cat daemon.exit)"
kill -TERM $sim_pid 2>/dev/null; wait $sim_pid
sleep 0.5
kill -INT $candump_pid 2>/dev/null; wait $candump_pid 2>/dev/null
"$py" "$root/scripts/vcan_check.py" "$out" > check.log 2>&1
code=$?
cat check.log
tail -n 1 check.log > result
echo $code > result.code
exit $code
