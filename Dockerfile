# CPU image of scenegrasp, built from the same set-up script that CI runs.
#   docker build -t scenegrasp .                      (CPU, torch 2.13.0 CPU wheel)
#   docker build --build-arg TORCH_VERSION=2.13.0+cu128 -t scenegrasp:cuda .   (CUDA variant, needs a CUDA wheel index)
FROM python:3.11-slim-bookworm
ARG TORCH_VERSION=2.13.0
ENV TORCH_VERSION=${TORCH_VERSION} MUJOCO_GL=egl DEBIAN_FRONTEND=noninteractive
WORKDIR /opt/scenegrasp
COPY . .
RUN bash scripts/setup.sh
EXPOSE 8000 50051
ENTRYPOINT [".venv/bin/scenegrasp"]
CMD ["bench", "single", "--planner", "oracle,naive", "--objects", "ycb:004_sugar_box,013_apple", "--angles", "45,90", "--orientations", "2", "--out", "/tmp/bench"]
