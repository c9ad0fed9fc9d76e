# pastel's images: `cpu` (laptops, CPU workers, CI-like runs) and `cuda` (GPU workers: CUDA torch and gsplat).
#   docker build --target cpu  -t pastel:cpu  .
#   docker build --target cuda -t pastel:cuda .
# Both install through the same pins as `make`: requirements/torch.txt (torch, exactly pinned) from the
# build's PyTorch index, then the project from pyproject.toml (the `gpu` extra pins gsplat).
# tests/deploy/test_docker.py checks these steps against the pins. There is no Docker engine on the CI
# machine, so the images are not built there (README, "Deployment").
# The container runs as the non-root user `pastel` (uid 1000); its entrypoint is the `pastel` CLI
# (deploy/docker-entrypoint.sh also runs a Prefect worker's `prefect flow-run execute`).

ARG PYTHON_IMAGE=python:3.11-slim-bookworm
# CUDA images: the toolkit (nvcc) builds gsplat's kernels ahead of time in the build stage; the runtime
# image needs only the CUDA runtime. The PyTorch index must match the CUDA major version.
ARG CUDA_DEVEL_IMAGE=nvidia/cuda:13.0.2-cudnn-devel-ubuntu24.04
ARG CUDA_RUNTIME_IMAGE=nvidia/cuda:13.0.2-cudnn-runtime-ubuntu24.04
ARG TORCH_INDEX_CPU=https://download.pytorch.org/whl/cpu
ARG TORCH_INDEX_CUDA=https://download.pytorch.org/whl/cu130
# GPU architectures gsplat is compiled for (A100, A10/RTX 30xx, L4/RTX 40xx, H100/H200).
ARG TORCH_CUDA_ARCH_LIST="8.0;8.6;8.9;9.0"

# ------------------------------------------------------------------------------------------- source
# What both images install: the pins first (their layer is reused while only the code changes), then the code.
FROM scratch AS source
COPY requirements /opt/pastel/requirements
COPY pyproject.toml README.md /opt/pastel/
COPY pastel_core /opt/pastel/pastel_core
COPY tasks /opt/pastel/tasks
COPY flows /opt/pastel/flows
COPY bench /opt/pastel/bench
COPY deploy /opt/pastel/deploy

# ---------------------------------------------------------------------------------------------- cpu
FROM ${PYTHON_IMAGE} AS cpu
ARG TORCH_INDEX_CPU
# libusb-1.0-0: required by `import open3d` (as scripts/system-deps.sh installs for `make`);
# libgl1, libgomp1: the open3d / OpenCV runtime.
RUN apt-get update \
 && apt-get install -y --no-install-recommends libusb-1.0-0 libgl1 libgomp1 \
 && rm -rf /var/lib/apt/lists/*
RUN useradd --create-home --uid 1000 pastel
WORKDIR /opt/pastel
COPY --from=source /opt/pastel/requirements ./requirements
RUN pip install --no-cache-dir --index-url ${TORCH_INDEX_CPU} -r requirements/torch.txt
COPY --from=source /opt/pastel ./
RUN pip install --no-cache-dir '.[dask,s3]' \
 && install -m 0755 deploy/docker-entrypoint.sh /usr/local/bin/pastel-entrypoint
USER pastel
# PASTEL_ROOT: where deploy/prefect.yaml's pull step finds the flows; PASTEL_HOME: pastel's work folder.
ENV PASTEL_ROOT=/opt/pastel PASTEL_HOME=/home/pastel/work
ENTRYPOINT ["pastel-entrypoint"]
CMD ["--help"]

# ---------------------------------------------------------------------------------------------- cuda
FROM ${CUDA_DEVEL_IMAGE} AS cuda-build
ARG TORCH_INDEX_CUDA
ARG TORCH_CUDA_ARCH_LIST
ENV TORCH_CUDA_ARCH_LIST=${TORCH_CUDA_ARCH_LIST} DEBIAN_FRONTEND=noninteractive
RUN apt-get update \
 && apt-get install -y --no-install-recommends python3 python3-venv python3-dev build-essential ninja-build git \
 && rm -rf /var/lib/apt/lists/*
RUN python3 -m venv /opt/venv
ENV PATH=/opt/venv/bin:$PATH
WORKDIR /opt/pastel
COPY --from=source /opt/pastel/requirements ./requirements
RUN pip install --no-cache-dir --index-url ${TORCH_INDEX_CUDA} -r requirements/torch.txt
COPY --from=source /opt/pastel ./
# gsplat's CUDA kernels are compiled here, at install (not by its JIT on the first render: no nvcc at run time).
RUN pip install --no-cache-dir --no-build-isolation '.[gpu,dask,s3]'

FROM ${CUDA_RUNTIME_IMAGE} AS cuda
ENV DEBIAN_FRONTEND=noninteractive
RUN apt-get update \
 && apt-get install -y --no-install-recommends python3 libusb-1.0-0 libgl1 libgomp1 \
 && rm -rf /var/lib/apt/lists/*
RUN (userdel --remove ubuntu 2>/dev/null || true) && useradd --create-home --uid 1000 pastel
COPY --from=cuda-build /opt/venv /opt/venv
COPY --from=cuda-build /opt/pastel /opt/pastel
RUN install -m 0755 /opt/pastel/deploy/docker-entrypoint.sh /usr/local/bin/pastel-entrypoint
ENV PATH=/opt/venv/bin:$PATH PASTEL_ROOT=/opt/pastel PASTEL_HOME=/home/pastel/work
WORKDIR /opt/pastel
USER pastel
ENTRYPOINT ["pastel-entrypoint"]
CMD ["--help"]
