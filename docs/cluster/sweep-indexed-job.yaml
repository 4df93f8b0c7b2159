# A 10 000-run study of experiment 1 as a Kubernetes Indexed Job: 100
# completions of 100 runs each (5 000 perturbation sets x 2 noise seeds),
# 20 pods at a time, every shard's table on one shared volume; then a Job
# that merges them. Each pod's shard is its JOB_COMPLETION_INDEX of
# --shard-count 100 (the Job's completions). The image holds the release
# binary as /usr/local/bin/srx-controller and the repository's experiments/
# under /srx. Not run here (see docs/results.md, "Sweeps on a cluster").
#
#   kubectl apply -f docs/cluster/sweep-indexed-job.yaml
#   kubectl wait --for=condition=complete job/srx-sweep --timeout=2h
#   kubectl apply -f - <<< "$(sed -n '/^# merge:/,$p' docs/cluster/sweep-indexed-job.yaml | sed 1d)"
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: srx-sweep-results
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests:
      storage: 1Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: srx-sweep
spec:
  completionMode: Indexed
  completions: 100
  parallelism: 20
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: sweep
          image: registry.example/srx-controller:latest
          workingDir: /srx
          command:
            - srx-controller
            - sweep
            - --experiment=experiments/visual-tracking.toml
            - --runs=5000
            - --seeds=2
            - --seed=1
            - --jobs=4
            - --shard-count=100
            - --out=/results/shards
          resources:
            requests: {cpu: "4", memory: 512Mi}
            limits: {cpu: "4", memory: 1Gi}
          volumeMounts:
            - {name: results, mountPath: /results}
      volumes:
        - name: results
          persistentVolumeClaim: {claimName: srx-sweep-results}
---
# merge: apply once srx-sweep has completed.
apiVersion: batch/v1
kind: Job
metadata:
  name: srx-sweep-merge
spec:
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: registry.example/srx-controller:latest
          command: [srx-controller, sweep, merge, --out=/results/study, /results/shards]
          volumeMounts:
            - {name: results, mountPath: /results}
      volumes:
        - name: results
          persistentVolumeClaim: {claimName: srx-sweep-results}
