# pastel's Prefect deployments. From the repository root (entrypoints are relative to it):
#   prefect --no-prompt deploy --prefect-file deploy/prefect.yaml --all
# deploy/README.md walks through the whole path: server, work pools, workers, the nightly benchmark.
#
# Three work pools, one per kind of infrastructure:
#   pastel-process     a single machine: `prefect worker start --pool pastel-process` in a checkout with pastel
#                      installed; PASTEL_ROOT is that checkout (the flow runs in it)
#   pastel-docker      a Docker host: the image built from ./Dockerfile (target cuda or cpu), data and results
#                      bind-mounted at /data and /results
#   pastel-kubernetes  a cluster: deploy/kubernetes/base-job-template.json (one GPU, the dataset and result
#                      volumes); create the pool with `--base-job-template` so every run gets them
# Every worker of one job must reach the same Prefect API (PREFECT_API_URL) and the same result storage (the
# store's root: a shared volume, and optionally store.results_url for Prefect's records).
name: pastel
prefect-version: 3.9.8

build: null
push: null

# Run-time, on the worker's machine: the flow's files are in $PASTEL_ROOT (a checkout, or /opt/pastel in the
# image, where the Dockerfile sets PASTEL_ROOT).
pull:
  - prefect.deployments.steps.set_working_directory:
      directory: "{{ $PASTEL_ROOT }}"

definitions:
  env: &env
    # the UI shows the logs of pastel's progress and library, not only Prefect's own
    PREFECT_LOGGING_EXTRA_LOGGERS: pastel,pastel_core
    PREFECT_LOGGING_TO_API_WHEN_MISSING_FLOW: ignore
    PREFECT_SERVER_ANALYTICS_ENABLED: "false"
    DO_NOT_TRACK: "1"
  work_pools:
    process: &process
      name: pastel-process
      work_queue_name: default
      job_variables:
        env: *env
    docker: &docker
      name: pastel-docker
      work_queue_name: default
      job_variables:
        image: "{{ $PASTEL_IMAGE }}"
        image_pull_policy: IfNotPresent
        env: *env
        volumes:
          - "{{ $PASTEL_DATA }}:/data:ro"
          - "{{ $PASTEL_RESULTS }}:/results"
    kubernetes: &kubernetes
      name: pastel-kubernetes
      work_queue_name: default
      job_variables:
        image: "{{ $PASTEL_IMAGE }}"
        env: *env
  # Parameters as the flows take them (validated by Prefect against the flows' signatures at every run).
  dataset_job: &dataset_job
    root: /data/dycheck
    out: /results/runs/dycheck
    store:
      root: /results/store
    job: &job
      scenes_at_once: 2
  nightly: &nightly
    root: /data/dycheck
    out: /results/benchmark/dycheck
    store:
      root: /results/store
    dataset: dycheck
    preset: paper
    history: /results/benchmark/history
    job: *job
  # The heavy stages (prior, fit, refine, render) of every flow of one pool take slots of one global
  # concurrency limit, sized once per pool to its GPUs (deploy/README.md): pastel-heavy for the process pool
  # (the same limit `pastel run` takes on this server), pastel-heavy-docker for the Docker host. A Kubernetes
  # pod has GPUs of its own: its job takes a limit private to it (heavy_limit null) with gpu_count slots.
  docker_job: &docker_job
    scenes_at_once: 2
    heavy_limit: pastel-heavy-docker
  kubernetes_job: &kubernetes_job
    scenes_at_once: 2
    heavy_limit: null
    heavy_at_once: 1
  every_night: &every_night
    - cron: "0 3 * * *"
      timezone: UTC
      active: true

deployments:
  # On demand: `prefect deployment run reconstruct-dataset/dataset-kubernetes --param root=/data/kubric4d ...`
  - name: dataset-process
    description: Every scene of a dataset root on one machine (on demand).
    entrypoint: flows/dataset.py:reconstruct_dataset
    tags: [pastel, dataset]
    parameters:
      <<: *dataset_job
      root: ./data/dycheck
      out: ./runs/dycheck
      store:
        root: ./.pastel/store
    work_pool: *process
  - name: dataset-docker
    description: Every scene of a dataset root in the pastel image on a Docker host (on demand).
    entrypoint: flows/dataset.py:reconstruct_dataset
    tags: [pastel, dataset]
    parameters:
      <<: *dataset_job
      job: *docker_job
    work_pool: *docker
  - name: dataset-kubernetes
    description: Every scene of a dataset root as a GPU job on Kubernetes (on demand).
    entrypoint: flows/dataset.py:reconstruct_dataset
    tags: [pastel, dataset]
    parameters:
      <<: *dataset_job
      job: *kubernetes_job
    work_pool: *kubernetes

  # Nightly at 03:00 UTC; one run at a time (a slow night never overlaps the next).
  - name: nightly-process
    description: Nightly DyCheck benchmark on one machine, compared with last night and the paper.
    entrypoint: flows/benchmark.py:benchmark
    tags: [pastel, benchmark]
    parameters:
      <<: *nightly
      root: ./data/dycheck
      out: ./runs/benchmark/dycheck
      store:
        root: ./.pastel/store
      history: ./runs/benchmark/history
    schedules: *every_night
    concurrency_limit: 1
    work_pool: *process
  - name: nightly-docker
    description: Nightly DyCheck benchmark in the pastel image on a Docker host.
    entrypoint: flows/benchmark.py:benchmark
    tags: [pastel, benchmark]
    parameters:
      <<: *nightly
      job: *docker_job
    schedules: *every_night
    concurrency_limit: 1
    work_pool: *docker
  - name: nightly-kubernetes
    description: Nightly DyCheck benchmark as a GPU job on Kubernetes.
    entrypoint: flows/benchmark.py:benchmark
    tags: [pastel, benchmark]
    parameters:
      <<: *nightly
      job: *kubernetes_job
    schedules: *every_night
    concurrency_limit: 1
    work_pool: *kubernetes
