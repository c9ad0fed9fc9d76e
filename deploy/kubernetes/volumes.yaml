# The two volumes every pastel flow-run pod mounts (deploy/kubernetes/base-job-template.json):
#   pastel-data     the datasets, read-only at /data (fill it once, e.g. with a copy pod or from NFS)
#   pastel-results  runs, the artifact store and Prefect's results at /results; ReadWriteMany, so that the
#                   pods of one job and of the next night's job share the cache
# Set storageClassName to a class of your cluster that offers ReadWriteMany (NFS, CephFS, EFS, Filestore ...).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: pastel-data
  namespace: pastel
spec:
  accessModes: [ReadOnlyMany]
  resources:
    requests:
      storage: 500Gi
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: pastel-results
  namespace: pastel
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests:
      storage: 1Ti
