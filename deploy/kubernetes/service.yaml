apiVersion: v1
kind: Service
metadata:
  name: servopath
  labels:
    app.kubernetes.io/name: servopath
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: servopath
  ports:
    - name: http
      port: 80
      targetPort: http
      protocol: TCP
