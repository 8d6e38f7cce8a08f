apiVersion: apps/v1
kind: Deployment
metadata:
  name: rigless-proxy
spec:
  replicas: 1
