# Values for Prefect's worker Helm chart (prefect/prefect-worker): a Kubernetes worker of the pool
# pastel-kubernetes that talks to the self-hosted server installed in the same namespace.
#   helm install pastel-worker prefect/prefect-worker --namespace pastel -f deploy/kubernetes/worker-values.yaml
worker:
  apiConfig: selfHostedServer
  selfHostedServerApiConfig:
    apiUrl: http://prefect-server.pastel.svc.cluster.local:4200/api
  config:
    workPool: pastel-kubernetes
    type: kubernetes
