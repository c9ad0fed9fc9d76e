# CPU image of pastel; the CUDA worker image lands with the deployment issue.
# Installs through the same pins as `make` (pyproject.toml; torch==2.13.0 from
# PyTorch's CPU index). Not buildable on the CI machine: it has no Docker engine.
FROM python:3.11-slim-bookworm AS cpu

# libusb-1.0-0: required by `import open3d`; libgl1, libgomp1: open3d / OpenCV runtime.
RUN apt-get update \
 && apt-get install -y --no-install-recommends libusb-1.0-0 libgl1 libgomp1 \
 && rm -rf /var/lib/apt/lists/*

RUN useradd --create-home --uid 1000 pastel
WORKDIR /opt/pastel
COPY pyproject.toml README.md ./
COPY pastel_core ./pastel_core
COPY tasks ./tasks
COPY flows ./flows
COPY bench ./bench
RUN pip install --no-cache-dir torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu \
 && pip install --no-cache-dir .

USER pastel
ENV PASTEL_HOME=/home/pastel/work
ENTRYPOINT ["pastel"]
CMD ["--help"]
