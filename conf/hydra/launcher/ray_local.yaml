# Ray launcher on a local Ray started on loopback (no dashboard, no usage stats).
# Past one machine: set ray.init.address to your cluster (e.g. "ray://head:10001"),
# or use hydra/launcher=ray_aws (see the Hydra Ray launcher docs).
defaults:
  - ray
  - _self_
ray:
  init:
    address: null
    include_dashboard: false
    num_cpus: 2
    _node_ip_address: 127.0.0.1
  remote:
    num_cpus: 1
