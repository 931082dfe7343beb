"""Generated gRPC stubs of proto/scenegrasp/v1/planner.proto (scripts/gen_proto.sh); do not edit."""
