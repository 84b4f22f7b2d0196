# The service on replicas sharing one PostgreSQL (docs/deploy.md): the connection secret, the
# token secret, a Deployment of three `reasonable serve` replicas and the Service in front.
# Build and push the image (`docker build -t reasonable:0.1.0 .`), put the database's URL and
# a token in the secrets, then:
#
#   kubectl apply -f deploy/k8s/service.yaml
#   kubectl rollout status deployment/reasonable
#   kubectl port-forward service/reasonable 8080:80
#
# The database is one the cluster reaches (a managed PostgreSQL 13 or later, or your own);
# the replicas create their tables on first start. Any replica serves any run, so the
# Service needs no session affinity; a pod that dies has its runs closed as interrupted by
# another within the lease (--lease-s, 10 s).
apiVersion: v1
kind: Secret
metadata:
  name: reasonable-postgres
type: Opaque
stringData:
  # postgres://USER:PASSWORD@HOST:5432/DATABASE (no TLS in this build: a private network)
  url: postgres://reasonable:CHANGE-ME@postgres.default.svc:5432/reasonable
---
apiVersion: v1
kind: Secret
metadata:
  name: reasonable-tokens
type: Opaque
stringData:
  # One bearer token per line, 16 characters or more.
  tokens: CHANGE-ME-TO-A-LONG-RANDOM-TOKEN
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: reasonable
  labels:
    app.kubernetes.io/name: reasonable
spec:
  replicas: 3
  selector:
    matchLabels:
      app.kubernetes.io/name: reasonable
  template:
    metadata:
      labels:
        app.kubernetes.io/name: reasonable
    spec:
      # Above --shutdown-grace-s: the runs record their end before the pod goes.
      terminationGracePeriodSeconds: 30
      containers:
        - name: serve
          image: reasonable:0.1.0
          args:
            - serve
            - --addr=0.0.0.0:8080
            - --token-file=/run/secrets/reasonable/tokens
            - --max-queued=256
            - --shutdown-grace-s=20
          env:
            - name: REASONABLE_DB
              valueFrom:
                secretKeyRef:
                  name: reasonable-postgres
                  key: url
            # The names clients reach the Service by (and the probes' Host).
            - name: REASONABLE_ALLOWED_HOSTS
              value: "reasonable,reasonable.default.svc,localhost"
          ports:
            - name: http
              containerPort: 8080
          readinessProbe:
            httpGet:
              path: /healthz
              port: http
              httpHeaders:
                - name: Host
                  value: localhost
            periodSeconds: 5
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
              httpHeaders:
                - name: Host
                  value: localhost
            periodSeconds: 10
            failureThreshold: 3
          resources:
            requests:
              cpu: "2"
              memory: 256Mi
            limits:
              memory: 1Gi
          volumeMounts:
            - name: tokens
              mountPath: /run/secrets/reasonable
              readOnly: true
      volumes:
        - name: tokens
          secret:
            secretName: reasonable-tokens
---
apiVersion: v1
kind: Service
metadata:
  name: reasonable
spec:
  selector:
    app.kubernetes.io/name: reasonable
  ports:
    - name: http
      port: 80
      targetPort: http
