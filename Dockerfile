# pbrl on an NVIDIA GPU machine: CUDA runtime, the NVIDIA Vulkan ICD for SAPIEN, the same set-up.
# Run with: docker run --gpus all -e NVIDIA_DRIVER_CAPABILITIES=all pbrl ./run.sh test
FROM nvidia/cuda:12.4.1-cudnn-runtime-ubuntu22.04
ENV DEBIAN_FRONTEND=noninteractive NVIDIA_DRIVER_CAPABILITIES=all
RUN apt-get update && apt-get install -y --no-install-recommends \
        python3.11 python3.11-venv python3-pip libvulkan1 libgl1 libglib2.0-0 git ca-certificates \
    && rm -rf /var/lib/apt/lists/* \
    && mkdir -p /usr/share/vulkan/icd.d \
    && printf '{"file_format_version":"1.0.0","ICD":{"library_path":"libGLX_nvidia.so.0","api_version":"1.3.0"}}\n' \
        > /usr/share/vulkan/icd.d/nvidia_icd.json
WORKDIR /pbrl
COPY . .
# The NVIDIA driver (and so nvidia-smi) is injected at run time, so the set-up runs then too; here
# we prepare the venv and the Python packages (PyPI's torch 2.13.0 is the CUDA build).
RUN PBRL_PYTHON=python3.11 bash -c 'python3.11 -m venv .venv && .venv/bin/pip install -q torch==2.13.0 && .venv/bin/pip install -q -e ".[test]" -c scripts/constraints.txt'
CMD ["./run.sh", "demo"]
