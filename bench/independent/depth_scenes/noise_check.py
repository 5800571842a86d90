import sys, time, numpy as np, render as R
v=R.pick_variant('auto'); import mitsuba as mi; mi.set_variant(v)
sc=sys.argv[1]
objs,C=R.build_scene_geometry(sc)
def mk(sampler='independent', rr=5, spp=64):
    d=R.mi_scene_dict(objs,C,spp); d['sensor']['sampler']={'type':sampler,'sample_count':spp}; d['integrator']['rr_depth']=rr
    s=mi.load_dict(d); return s, mi.traverse(s)
pts=R.sphere_cap_points(C,0.6,281,0.05)
O,Rcw=R.camera_pose(C); K=R.intrinsics()
oscene=mi.load_dict(R.mi_scene_dict(objs,C,4,only_objects=True))
uu,vv=np.meshgrid(np.arange(160.),np.arange(120.))
d=np.stack([(uu-K['cx'])/K['fx'],(vv-K['cy'])/K['fy'],np.ones_like(uu)],-1).reshape(-1,3); d/=np.linalg.norm(d,axis=1,keepdims=True); dw=d@Rcw
si=oscene.ray_intersect(mi.Ray3f(o=mi.Point3f(*[float(x) for x in O]),d=mi.Vector3f(*[dw[:,i].astype(np.float32) for i in range(3)])))
m=np.array(si.is_valid()).reshape(120,160)
for li in (100,200):
    pos=pts[li]
    s,p=mk('independent',5,256)
    p['light.position']=mi.Point3f(*[float(x) for x in pos]); p['light.intensity.value']=mi.Color3f(0.3); p.update()
    ref=np.zeros((120,160,3))
    for k in range(16): ref+=np.array(mi.render(s,spp=256,seed=5000+k))/16
    for smp,rr in (('multijitter',8),):
        s,p=mk(smp,rr,64)
        p['light.position']=mi.Point3f(*[float(x) for x in pos]); p['light.intensity.value']=mi.Color3f(0.3); p.update()
        mi.render(s,spp=64,seed=1)
        t=time.time(); a=np.array(mi.render(s,spp=64,seed=7)); dt=time.time()-t
        e=(a-ref)[m]; print(li,smp,rr,'%.3fs'%dt,'obj mean %.4f rmse %.4f p99 %.4f max %.3f; bg rmse %.4f'%(ref[m].mean(),np.sqrt((e**2).mean()),np.percentile(np.abs(e),99),np.abs(e).max(),np.sqrt(((a-ref)[~m]**2).mean())))
