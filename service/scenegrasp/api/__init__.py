"""The front doors: request schemas, the error table, the warm planning service, HTTP, gRPC and the server process."""
