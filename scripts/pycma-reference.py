#!/usr/bin/env python3
"""The reference costs of sim-runtime/src/optimize/cmaes.rs's efficiency test:
median evaluations of pycma (pip install cma; plain CMA-ES, CMA_active=False)
to 1e-10 on the sphere, the ellipsoid (condition 1e6) and Rosenbrock in 8-D,
from the same start and spread as the test, seeds 1-11, one run each."""
import cma, numpy as np, statistics
def sphere(x): return float(np.sum(np.asarray(x)**2))
def ellipsoid(x):
    x=np.asarray(x); n=len(x); return float(sum(1e6**(i/(n-1))*x[i]**2 for i in range(n)))
def rosen(x):
    x=np.asarray(x); return float(sum(100*(x[1:]-x[:-1]**2)**2+(1-x[:-1])**2))
for name,f,m,s in [("sphere",sphere,3.0,2.0),("ellipsoid",ellipsoid,3.0,2.0),("rosenbrock",rosen,0.0,0.5)]:
    ev=[]
    for seed in range(1,12):
        es=cma.CMAEvolutionStrategy([m]*8, s, {'seed':seed,'ftarget':1e-10,'CMA_active':False,'verbose':-9,'tolfun':0,'tolx':0,'tolfunhist':0,'maxfevals':200000})
        es.optimize(f)
        ev.append(es.result.evaluations if es.result.fbest<=1e-10 else 200000)
    print(name, statistics.median(ev), sorted(ev))
