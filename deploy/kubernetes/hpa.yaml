apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: servopath
  labels:
    app.kubernetes.io/name: servopath
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: servopath
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
