"""Generated gRPC stubs of proto/scenegrasp/v2/planner.proto (scripts/gen_proto.sh); do not edit."""
