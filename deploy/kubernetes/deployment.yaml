apiVersion: apps/v1
kind: Deployment
metadata:
  name: servopath
  labels:
    app.kubernetes.io/name: servopath
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: servopath
  template:
    metadata:
      labels:
        app.kubernetes.io/name: servopath
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "8080"
        prometheus.io/path: /metrics
    spec:
      # Longer than SERVOPATH_SHUTDOWN_GRACE_S: requests in flight finish after SIGTERM.
      terminationGracePeriodSeconds: 40
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: servopath
          image: servopath:0.1.0
          imagePullPolicy: IfNotPresent
          ports:
            - name: http
              containerPort: 8080
              protocol: TCP
          env:
            - name: SERVOPATH_BIND
              value: "0.0.0.0:8080"
            - name: SERVOPATH_LOG_FORMAT
              value: json
            - name: SERVOPATH_SHUTDOWN_GRACE_S
              value: "30"
            - name: SERVOPATH_CONCURRENCY_LIMIT
              value: "256"
            - name: SERVOPATH_AUTH_TOKEN
              valueFrom:
                secretKeyRef:
                  name: servopath
                  key: auth-token
                  optional: true
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 10
            timeoutSeconds: 2
            failureThreshold: 3
          readinessProbe:
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 5
            timeoutSeconds: 2
            failureThreshold: 2
          resources:
            requests:
              cpu: 250m
              memory: 32Mi
            limits:
              cpu: "1"
              # Under load servopath holds about 10 MiB; one answer at the default
              # SERVOPATH_MAX_OUTPUT (1,000,000 samples × points, an 80 MB JSON body)
              # peaks at about 113 MiB, and the work budget lets one such run at a time
              # (144 MiB measured with four sent at once). Lower SERVOPATH_MAX_OUTPUT
              # with this limit: about 120 bytes per sample × point. Request bodies
              # over 64 KiB being read hold at most SERVOPATH_BODY_BUDGET_BYTES
              # (64 MiB; 256 clients sending 1 MiB slowly peaked at 74 MiB), smaller
              # ones at most 64 KiB × SERVOPATH_CONCURRENCY_LIMIT (16 MiB).
              memory: 256Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            runAsNonRoot: true
            capabilities:
              drop:
                - ALL
