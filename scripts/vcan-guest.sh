#!/bin/sh
# Inside the VM (or on a host with SocketCAN): the simulator and the daemon over
# socketcan on vcan0 in lockstep, running the paper's daisy from its initial error
# (as the demo does; a holding daemon would make the check's bounds and convergence
# empty), candump beside them, then the check; then the
# bus contract suite (tests/test_back2back.py) on socketcan. Both decide the result.
#   scripts/vcan-guest.sh OUT_DIR PROJECT_DIR
set -u
out="$1"; root="$2"; py="$root/.venv/bin/python"
step() { echo "vcan-test: $*"; }
if [ ! -e /sys/class/net/vcan0 ]; then
  # MTU 72: vcan0 carries CAN FD frames too (a vcan0 made elsewhere keeps its MTU)
  modprobe vcan && ip link add dev vcan0 type vcan && ip link set vcan0 mtu 72 \
    || { echo "vcan-test: cannot create vcan0" > "$out/result"; exit 1; }
fi
ip link set up vcan0
cd "$out"
cat > vcan.toml <<TOML
[can]
interface = "socketcan"
channel = "vcan0"
[trajectory]
duration_s = 25.0
approach = "none"
[daemon]
on_start = "trajectory"
startup_timeout_s = 300.0
arming_timeout_s = 120.0
lockstep_timeout_s = 60.0
[logging]
folder = "$out"
TOML
# -r: a receive buffer that rides out the guest being starved (TCG on a loaded host); -d: say so if not
candump -L -d -r 16777216 vcan0 > candump.log &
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
# candump can lag far behind on a starved guest (TCG on a loaded host) and drops what it has not read
# when it is stopped: let it drain its receive buffer first (its file stops growing for 2 s)
prev=-1; still=0; i=0
while [ $still -lt 2 ] && [ $i -lt 300 ]; do
  sleep 1; i=$((i + 1))
  size=$(wc -c < candump.log)
  if [ "$size" -eq "$prev" ]; then still=$((still + 1)); else still=0; fi
  prev=$size
done
step "candump drained after ${i} s"
kill -INT $candump_pid 2>/dev/null; wait $candump_pid 2>/dev/null
"$py" "$root/scripts/vcan_check.py" "$out" > check.log 2>&1
code=$?
cat check.log
hil="$(tail -n 1 check.log)"
step "contract suite on socketcan (tests/test_back2back.py -k socketcan)"
"$py" -m pytest -q -p no:cacheprovider --basetemp "$out/pytest" -k socketcan "$root/tests/test_back2back.py" \
  > contract.log 2>&1
contract=$?
cat contract.log
summary="$(grep -E '^[0-9]+ [a-z]+.* in [0-9.]+s' contract.log | tail -n 1 | sed -E 's/ in [0-9.]+s.*$//')"
case "$summary" in
  *passed*) ;;
  *) [ $contract -eq 0 ] && contract=1 ;;  # no test passed (none ran, or all skipped): not a pass
esac
if [ $code -eq 0 ] && [ $contract -eq 0 ]; then
  echo "$hil; socketcan contract: ${summary}" > result
elif [ $code -eq 0 ]; then
  echo "vcan-test: FAILED: socketcan contract: ${summary:-no summary} (see contract.log in the guest log)" > result
else
  echo "$hil; socketcan contract: ${summary:-no summary}" > result
fi
[ $code -eq 0 ] && code=$contract
echo $code > result.code
exit $code
