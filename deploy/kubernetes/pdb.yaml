apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: servopath
  labels:
    app.kubernetes.io/name: servopath
spec:
  minAvailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: servopath
