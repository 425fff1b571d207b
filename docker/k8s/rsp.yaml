# RSP on Kubernetes: three rsp-servers as a StatefulSet (stable names rsp-server-0..2 through
# the headless Service) behind the nginx gateway (a Deployment) that routes each session to its
# owner by the x-rsp-session header. Clients talk to the rsp-gateway Service on port 8443.
# Everything is TLS, from the Secret rsp-tls (server and gateway certificates, the CA, and
# principals.json with the callers' token hashes), made before applying this file, e.g. with
# the test CA maker (replace it with your own CA for real use):
#   scripts/make-certs.sh tls rsp-gateway.example.org
#   kubectl create secret generic rsp-tls --from-file=tls/
#   kubectl apply -f docker/k8s/rsp.yaml
# Images: rsp-runtime and rsp-gateway, built from docker/Dockerfile (targets runtime, gateway)
# and pushed where the cluster can pull them. Scaling the StatefulSet also needs the gateway's
# backend list: regenerate the ConfigMap below (see the README, "Running many servers").
apiVersion: v1
kind: Service
metadata:
  name: rsp-server
  labels: {app.kubernetes.io/name: rsp-server}
spec:
  clusterIP: None  # Headless: one DNS name per pod, rsp-server-N.rsp-server.
  publishNotReadyAddresses: true  # The gateway resolves every backend at its start.
  selector: {app.kubernetes.io/name: rsp-server}
  ports:
    - {name: grpc, port: 50051, targetPort: grpc}
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: rsp-server
  labels: {app.kubernetes.io/name: rsp-server}
spec:
  serviceName: rsp-server
  replicas: 3
  podManagementPolicy: Parallel  # Replicas are independent; none waits for another.
  selector:
    matchLabels: {app.kubernetes.io/name: rsp-server}
  template:
    metadata:
      labels: {app.kubernetes.io/name: rsp-server}
    spec:
      securityContext: {runAsNonRoot: true, runAsUser: 10001, fsGroup: 10001}
      terminationGracePeriodSeconds: 30  # SIGTERM: sessions finish their queued work.
      containers:
        - name: rsp-server
          image: rsp-runtime:latest
          # Sessions live on the replica's own volume: a restarted pod gets them back (they are
          # restored before the health check says SERVING) and its robots resume.
          args: ["--listen", "0.0.0.0:50051", "--max-sessions", "100", "--log-level", "info",
                 "--data-dir", "/var/lib/rsp", "--fsync", "batch",
                 "--tls-cert", "/etc/rsp-tls/server.pem", "--tls-key", "/etc/rsp-tls/server.key",
                 "--tls-client-ca", "/etc/rsp-tls/ca.pem",
                 "--principals", "/etc/rsp-tls/principals.json",
                 "--max-sessions-per-principal", "20"]
          ports:
            - {name: grpc, containerPort: 50051}
          volumeMounts:
            - {name: sessions, mountPath: /var/lib/rsp}
            - {name: tls, mountPath: /etc/rsp-tls, readOnly: true}
          # The standard grpc.health.v1 service over TLS (the kubelet's own gRPC probe speaks
          # only plaintext), with the image's rsp-health.
          readinessProbe:
            exec:
              command: ["rsp-health", "--server", "127.0.0.1:50051",
                        "--tls-ca", "/etc/rsp-tls/ca.pem"]
            periodSeconds: 5
          livenessProbe:
            exec:
              command: ["rsp-health", "--server", "127.0.0.1:50051",
                        "--tls-ca", "/etc/rsp-tls/ca.pem"]
            periodSeconds: 10
            failureThreshold: 3
          resources:
            requests: {cpu: 500m, memory: 256Mi}
            limits: {memory: 2Gi}
      volumes:
        - name: tls
          secret: {secretName: rsp-tls, defaultMode: 0440}  # Read by the pod's fsGroup.
  volumeClaimTemplates:  # One claim per replica, kept across pod restarts and rescheduling.
    - metadata: {name: sessions}
      spec:
        accessModes: [ReadWriteOnce]
        resources: {requests: {storage: 10Gi}}
---
apiVersion: v1
kind: ConfigMap
metadata:
  name: rsp-gateway
  labels: {app.kubernetes.io/name: rsp-gateway}
data:
  # Generated: docker/gateway/render-config.sh --tls /etc/rsp-tls 0.0.0.0:8443
  #   rsp-server-0.rsp-server:50051 rsp-server-1.rsp-server:50051 rsp-server-2.rsp-server:50051
  #   (a test checks it is current)
  nginx.conf: |
    # The gateway in front of many rsp-servers: Debian's nginx with its gRPC proxy module.
    # render-config.sh fills in the listen address and the backends; main-context paths (pid, error
    # log) are left to the command line, so that one file serves a container, a pod and a test.
    worker_processes 1;

    events {
      worker_connections 4096;
    }

    http {
      access_log off;
      # In a temp/ folder of nginx's prefix (-p), so that the gateway runs as any user. gRPC bodies
      # are streamed, never buffered, but nginx makes these folders at start.
      client_body_temp_path temp/body;
      proxy_temp_path temp/proxy;
      fastcgi_temp_path temp/fastcgi;
      uwsgi_temp_path temp/uwsgi;
      scgi_temp_path temp/scgi;

      # The unit of scale is the session: every call of one session goes to the server that owns it,
      # chosen by the session id that RSP's clients send in the x-rsp-session header. The client
      # proposes the id, so CreateSession is routed exactly like the calls that follow it.
      # Consistent (ketama) hashing: adding a server to N moves about 1/(N+1) of the sessions.
      # Calls without the header (ListSessions, health checks) go round-robin.
      upstream rsp_servers {
        hash $http_x_rsp_session consistent;
        server rsp-server-0.rsp-server:50051 max_fails=0;
        server rsp-server-1.rsp-server:50051 max_fails=0;
        server rsp-server-2.rsp-server:50051 max_fails=0;
        keepalive 32;
      }

      server {
        listen 0.0.0.0:8443 ssl http2;
        ssl_certificate /etc/rsp-tls/gateway.pem;
        ssl_certificate_key /etc/rsp-tls/gateway.key;
        ssl_protocols TLSv1.2 TLSv1.3;

        # Sensor streams and watchers last as long as a run, and may idle while a robot waits.
        client_max_body_size 0;
        client_body_timeout 1h;
        keepalive_timeout 1h;
        keepalive_requests 1000000;
        grpc_read_timeout 1h;
        grpc_send_timeout 1h;

        location / {
          grpc_pass grpcs://rsp_servers;
          grpc_ssl_trusted_certificate /etc/rsp-tls/ca.pem;
          grpc_ssl_verify on;
          grpc_ssl_name rsp-server;
          grpc_ssl_certificate /etc/rsp-tls/gateway.pem;
          grpc_ssl_certificate_key /etc/rsp-tls/gateway.key;
          grpc_ssl_session_reuse on;
          # A session lives on its owner only: a call is never retried on another server (which
          # would answer NOT_FOUND, or worse, create the session twice).
          grpc_next_upstream off;
          error_page 502 504 = @owner_unavailable;
        }

        # The owner is down: a gRPC UNAVAILABLE that names it, instead of an HTTP 502.
        location @owner_unavailable {
          default_type application/grpc;
          add_header grpc-status 14 always;
          add_header grpc-message "rsp gateway: the session's server $upstream_addr is unavailable" always;
          return 204;
        }
      }
    }
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: rsp-gateway
  labels: {app.kubernetes.io/name: rsp-gateway}
spec:
  replicas: 2  # Stateless: every gateway computes the same session -> server routes.
  selector:
    matchLabels: {app.kubernetes.io/name: rsp-gateway}
  template:
    metadata:
      labels: {app.kubernetes.io/name: rsp-gateway}
    spec:
      securityContext: {runAsNonRoot: true, runAsUser: 10002, fsGroup: 10002}
      containers:
        - name: nginx
          image: rsp-gateway:latest
          ports:
            - {name: grpc, containerPort: 8443}
          volumeMounts:
            - {name: config, mountPath: /etc/rsp-gateway, readOnly: true}
            - {name: tls, mountPath: /etc/rsp-tls, readOnly: true}
          readinessProbe:
            tcpSocket: {port: grpc}
            periodSeconds: 5
      volumes:
        - name: config
          configMap: {name: rsp-gateway}
        - name: tls
          secret: {secretName: rsp-tls, defaultMode: 0440}
---
apiVersion: v1
kind: Service
metadata:
  name: rsp-gateway
  labels: {app.kubernetes.io/name: rsp-gateway}
spec:
  selector: {app.kubernetes.io/name: rsp-gateway}
  ports:
    - {name: grpc, port: 8443, targetPort: grpc}
