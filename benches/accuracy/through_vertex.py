#!/usr/bin/env python3
"""The paraboloid's clean rows: a quadric fitted over two rings with a constant term (the jet's 6
unknowns) against one through the vertex (libigl's 5), in the PCA frame and in the exact
normal's, on meshes of the harness's generator (seed 2026): median H and K errors over the
interior vertices outside the 2 h band. A scratch check for docs/estimators-log.md ("Normals by nested
jets"), not part of the harness.

    python3 benches/accuracy/through_vertex.py
"""
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from meshes import tessellate, mean_edge_length
from surfaces import by_name
import scipy.sparse as sp
rng=np.random.default_rng(2026)
s=by_name("paraboloid")[0]
for tess in ["regular","jitter0.2","graded","random"]:
    v,f=tessellate(s,tess,1000,rng)
    t=s.truth(v); h=mean_edge_length(v,f)
    n=len(v)
    r_=np.concatenate([f[:,0],f[:,1],f[:,2],f[:,1],f[:,2],f[:,0]]); c_=np.concatenate([f[:,1],f[:,2],f[:,0],f[:,0],f[:,1],f[:,2]])
    A=sp.coo_matrix((np.ones(len(r_)),(r_,c_)),shape=(n,n)).tocsr(); A.data[:]=1
    A2=(A+A@A).tocsr(); A2.data[:]=1
    keep=(np.abs(v[:,0])<0.8-2*h)&(np.abs(v[:,1])<0.8-2*h)
    kinds=["6 unknowns, PCA frame","5 unknowns, PCA frame","6 unknowns, exact-normal frame","5 unknowns, exact-normal frame"]
    res={k:[] for k in kinds}
    for i in np.where(keep)[0]:
        idx=np.unique(np.concatenate([[i],A2[i].indices]))
        d=v[idx]-v[i]
        c=d-d.mean(0); w,U=np.linalg.eigh(c.T@c); pca=U[:,0]
        if pca@t["n"][i]<0: pca=-pca
        for k in kinds:
            ez=pca if "PCA" in k else t["n"][i]
            ex=np.cross(ez,[1,0,0]); ex/=np.linalg.norm(ex); ey=np.cross(ez,ex)
            x,y,z=d@ex,d@ey,d@ez
            cols=[x,y,x*x,x*y,y*y]
            if k.startswith("6"): cols=[np.ones_like(x)]+cols
            a=np.linalg.lstsq(np.stack(cols,1),z,rcond=None)[0]
            if len(a)==6: a=a[1:]
            fx,fy,fxx,fxy,fyy=a[0],a[1],2*a[2],a[3],2*a[4]
            E,F,G=1+fx*fx,fx*fy,1+fy*fy; W=np.sqrt(1+fx*fx+fy*fy)
            L,Mm,N=fxx/W,fxy/W,fyy/W
            H=-(E*N-2*F*Mm+G*L)/(2*(E*G-F*F)); K=(L*N-Mm*Mm)/(E*G-F*F)
            rms=np.sqrt((t["k1"][i]**2+t["k2"][i]**2)/2)
            res[k].append((abs(H-t["H"][i])/rms, abs(K-t["K"][i])/abs(t["K"][i])))
    for k,r in res.items():
        r=np.array(r); print(tess,"|",k,"| median H %.3g %% K %.3g %%"%(100*np.median(r[:,0]),100*np.median(r[:,1])))
