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
      # Longer than SERVOPATH_SHUTDOWN_DELAY_S + SERVOPATH_SHUTDOWN_GRACE_S: after
      # SIGTERM /readyz fails while requests are still served (the endpoint is removed
      # meanwhile), then the requests in flight finish.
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
            - name: SERVOPATH_SHUTDOWN_DELAY_S
              value: "5"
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
              # Large JSON, CBOR and CSV answers are written 64 KiB at a time as the
              # client reads them (200 clients not reading 7 MB answers: 36 MiB peak);
              # request bodies hold at most SERVOPATH_BODY_BUDGET_BYTES (64 MiB) at
              # once, and the planning work at most SERVOPATH_WORK_BUDGET_BYTES
              # (256 MiB): with the process itself, within 512Mi.
              memory: 512Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            runAsNonRoot: true
            capabilities:
              drop:
                - ALL
