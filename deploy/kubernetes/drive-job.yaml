# Headless night drives rendered by a Kubernetes Indexed Job: pod k runs
# shard k of `completions` (JOB_COMPLETION_INDEX). On CPU nodes the image
# renders on Mesa's lavapipe; on GPU nodes add the vendor's resource
# (e.g. `nvidia.com/gpu: 1` under limits) and its runtime mounts the driver.
# When every pod has succeeded: night_drive --verify /data/drives
# The list below is a small demonstration (the project's tests run it);
# put your own in its place. Memory and time per frame: docs/BATCH.md.
apiVersion: v1
kind: ConfigMap
metadata:
  name: windshield-drive-list
data:
  run_list.json: |
    {
      "size": "160x90",
      "quality": "interactive",
      "start_s": 0.1,
      "frames": 1,
      "items": [
        {"seed": 7},
        {"seed": 8, "wipers": "off"},
        {"seed": 9, "wipers": "high"},
        {"seed": 10, "start_s": 0.2}
      ]
    }
---
apiVersion: batch/v1
kind: Job
metadata:
  name: windshield-drive
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: drive
          image: windshield-optics:0.1.0
          command: ["/usr/local/bin/run-shard.sh", "drive", "/spec/run_list.json", "/data/drives", "4"]
          env:
            - name: JOB_COMPLETION_INDEX
              valueFrom:
                fieldRef:
                  fieldPath: metadata.annotations['batch.kubernetes.io/job-completion-index']
          resources:
            requests:
              cpu: "2"
              memory: 2Gi
            limits:
              memory: 4Gi
          volumeMounts:
            - name: spec
              mountPath: /spec
            - name: data
              mountPath: /data
      volumes:
        - name: spec
          configMap:
            name: windshield-drive-list
        - name: data
          persistentVolumeClaim:
            claimName: windshield-data
