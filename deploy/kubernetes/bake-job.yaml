# A PSF library baked by a Kubernetes Indexed Job: pod k runs shard k of
# `completions` (its index in JOB_COMPLETION_INDEX, which Kubernetes sets
# for Indexed Jobs; written out below so the manifest says it). A pod that
# fails is retried on its own index; a re-run skips finished items.
# When every pod has succeeded, check the set and write index.json:
#   kubectl run --rm -i verify --image=windshield-optics:0.1.0 --command -- \
#     windshield-optics bake --verify /data/library   (with the same volume)
# Memory and time per item: docs/BATCH.md.
apiVersion: v1
kind: ConfigMap
metadata:
  name: windshield-bake-spec
data:
  spec.json: |
    {
      "seed": 24301,
      "glass_points_m": [[0.35, 0.45], [0.7, 0.4]],
      "incidences_deg": [0, 30],
      "planes_of_incidence_deg": [90],
      "wavelengths_nm": [450, 550, 650],
      "presets": ["interactive"]
    }
---
apiVersion: batch/v1
kind: Job
metadata:
  name: windshield-bake
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: bake
          image: windshield-optics:0.1.0
          command: ["/usr/local/bin/run-shard.sh", "bake", "/spec/spec.json", "/data/library", "4"]
          env:
            - name: JOB_COMPLETION_INDEX
              valueFrom:
                fieldRef:
                  fieldPath: metadata.annotations['batch.kubernetes.io/job-completion-index']
          resources:
            requests:
              cpu: "2"
              memory: 512Mi
            limits:
              memory: 1Gi
          volumeMounts:
            - name: spec
              mountPath: /spec
            - name: data
              mountPath: /data
      volumes:
        - name: spec
          configMap:
            name: windshield-bake-spec
        - name: data
          persistentVolumeClaim:
            claimName: windshield-data
