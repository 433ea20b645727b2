cd /work/main && source .venv/bin/activate
for s in $(cat runs/sib/unseen.txt); do
  nice -n 5 vividex evaluate reference --trajectory $s --env-kwargs "$(cat /tmp/mkw.json)" --episodes 5 --data-dir ../shared/vividex-data --out runs/sib/replay_$s > /dev/null 2>&1
done
